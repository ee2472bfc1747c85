"""`hexsitl evaluate`: the paper's fitness of a trained policy (folder or ONNX file)."""

from __future__ import annotations

import click

from hexsitl.atomic import check_file_target, output_file
from hexsitl.cli.options import PNG, force_option
from hexsitl.cli.progress import emit


@click.command()
@click.argument("policy", type=click.Path())
@click.option("--track", default=None, help="Track name or path (default: the training track).")
@click.option("--model", "model", default=None, help="Airframe override (default: the policy's).")
@click.option("--crash-means-zero", is_flag=True, help="The public code's rule: a crash scores 0.")
@click.option("--png", type=click.Path(dir_okay=False), default=None,
              help="Plot the flown trajectory (top view, by speed) to this new .png file.")
@force_option("the --png file")
@click.option("--json", "as_json", is_flag=True)
def evaluate(policy, track, model, crash_means_zero, png, force, as_json):
    """Fly POLICY (a training folder or policy.onnx) for 12 s from the start and count gates."""
    from hexsitl.learning import evaluate as run_eval

    if png:
        check_file_target(png, force=force, suffixes=PNG)  # before the flight
    result = run_eval(policy, track, crash_means_zero=crash_means_zero, airframe=model)
    data = result.to_dict()
    if png:
        from pathlib import Path

        from hexsitl.env.factory import resolve_inputs
        from hexsitl.learning.artifacts import TRACK
        from hexsitl.tracks.plot import save_track_png

        trk = track
        if trk is None:
            p = Path(policy)
            if p.suffix == ".onnx":
                from hexsitl.policy.onnx import OnnxPolicy

                trk = OnnxPolicy(p).track
            else:
                trk = str(p / TRACK)
        _, trk = resolve_inputs("hexacopter", trk)
        with output_file(png, force=force, suffixes=PNG) as tmp:
            save_track_png(trk, tmp, trajectory=result.trajectory, speeds=result.speeds, subtitle=_outcome(result),
                           dt=result.dt)
        data["png"] = png
    emit(data, as_json, lambda d: click.echo(
        f"gates {d['gates']}  lap time {d['lap_time'] if d['lap_time'] is None else round(d['lap_time'], 2)} s  "
        f"max reward {d['max_reward'] if d['max_reward'] is None else round(d['max_reward'], 2)}  "
        f"crashed {d['crashed']} ({d['crash']})"))


def _outcome(result) -> str:
    """The flight's result in words, for the figure's title."""
    seconds = result.steps * result.dt
    words = {"timeout": "no crash (the 12 s flight ran out)", "finished": "no crash, finished the track",
             "nonfinite": "non-finite state", "none": "no crash"}
    reason = words.get(result.crash, result.crash.replace("_", " "))
    end = f"crashed ({reason})" if result.crashed else reason
    lap = "" if result.lap_time is None else f", lap {result.lap_time:.2f} s"
    return f"{result.gates} gates in {seconds:.2f} s{lap}; {end}"
