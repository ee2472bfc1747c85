"""`hexsitl optimal`: the minimum-time flight of a body through a track, and its optimal fitness."""

from __future__ import annotations

import math

import click

from hexsitl.atomic import check_file_target, check_folder_target, output_file, output_folder
from hexsitl.cli.options import PNG, force_option
from hexsitl.cli.progress import emit
from hexsitl.optimal.config import MAX_LAPS

#: exit status of a solve that did not converge (bad input exits 2)
NOT_CONVERGED = 1


@click.command()
@click.argument("model")
@click.option("--track", default=None, help="Track name or path (default: a run's or policy's own track).")
@click.option("--physics", type=click.Choice(["paper", "realistic"]), default=None,
              help="Physics (default: a run's or policy's own, else paper).")
@click.option("--laps", type=click.IntRange(1, MAX_LAPS), default=1, show_default=True,
              help="Start-up laps from rest before the periodic steady lap.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
@click.option("--png", type=click.Path(dir_okay=False), default=None, help="Draw the flight to this new .png file.")
@click.option("--out", type=click.Path(file_okay=False), default=None,
              help="Write trajectory.csv, optimal.json and optimal.png into this new folder.")
@click.option("--tracker", is_flag=True,
              help="Also fly the flight closed loop (time-varying LQR) in the racing env and count its gates.")
@click.option("--gate-margin", type=click.FloatRange(0.0, 0.9), default=0.05, show_default=True,
              help="Cross each gate at least this far (m) inside its opening (more gives a tracker room).")
@force_option("the --png file or the --out folder")
def optimal(model, track, physics, laps, as_json, png, out, force, tracker, gate_margin):
    """Minimum-time flight of MODEL (airframe name/path, training folder or policy .onnx) through a track.

    From the fitness flight's start (at rest at the track start), through the gates by the env's
    rule, inside the bounds; prints the lap times and the optimal fitness (gates within 12 s).
    Exits 1 when IPOPT does not converge, 2 on bad input.
    """
    from hexsitl.errors import ConfigError
    from hexsitl.models.dynamics import Physics, PhysicsConfig
    from hexsitl.optimal import OptimalConfig, solve_optimal
    from hexsitl.optimal.inputs import resolve_body
    from hexsitl.optimal.io import FIGURE, SUMMARY, TRAJECTORY, write_summary, write_trajectory
    from hexsitl.optimal.plot import save_optimal_png
    from hexsitl.tracks import Track

    if png:
        check_file_target(png, force=force, suffixes=PNG)
    if out:
        check_folder_target(out, force=force)
    body, own_track, own_physics = resolve_body(model)
    if track is None and own_track is None:
        raise ConfigError(f"{model} is an airframe: name the track with --track")
    trk = track_arg if isinstance(track_arg := (track if track is not None else own_track), Track) \
        else Track.load(str(track_arg))
    phys = PhysicsConfig(Physics.parse(physics or own_physics or "paper"))
    result = solve_optimal(body, trk, phys, OptimalConfig(laps=laps, gate_margin=gate_margin))
    data = result.to_dict()
    if tracker and result.converged:
        from hexsitl.optimal.tracker import track_flight

        data["tracker_gates"], data["tracker_end"] = track_flight(result, body, trk, phys)
    if out:
        with output_folder(out, force=force) as tmp:
            write_summary(result, tmp / SUMMARY)
            if result.converged:
                write_trajectory(result, tmp / TRAJECTORY)
                save_optimal_png(result, trk, tmp / FIGURE)
        data["out"] = out
    if png and result.converged:
        with output_file(png, force=force, suffixes=PNG) as tmp:
            save_optimal_png(result, trk, tmp)
        data["png"] = png
    emit(data, as_json, _human)
    if not result.converged:
        raise SystemExit(NOT_CONVERGED)


def _human(d: dict) -> None:
    head = f"{d['body']} on {d['track']} ({d['physics']} physics, {d['laps']} start-up lap(s) + steady lap)"
    if not d["converged"]:
        click.echo(f"{head}: not converged ({d['reason']}); build {d['build_seconds']:.2f} s, "
                   f"solve {d['solve_seconds']:.2f} s")
        return
    laps = ", ".join(f"{x:.2f}" for x in d["lap_times"])
    click.echo(head)
    click.echo(f"optimal fitness {d['fitness']} gates in 12 s   total {d['total_time']:.2f} s   laps {laps} s   "
               f"steady lap {d['steady_lap_time']} s")
    click.echo(f"peaks: speed {d['peak_speed']:.2f} m/s, acceleration {d['peak_acceleration']:.1f} m/s^2, "
               f"tilt {d['peak_tilt_deg']:.1f} deg")
    stages = "; ".join(f"{s['name']}: {s['status']} ({s['iterations']} it, {s['seconds']:.2f} s)" for s in d["stages"])
    click.echo(f"IPOPT {d['status']}   build {d['build_seconds']:.2f} s   solve {d['solve_seconds']:.2f} s "
               f"({stages})")
    if "tracker_gates" in d:
        click.echo(f"tracker (time-varying LQR, racing env, 12 s): {d['tracker_gates']} gates "
                   f"({d['tracker_end']})")
    if math.isfinite(d["total_time"]) and "out" in d:
        click.echo(f"wrote {d['out']}")
