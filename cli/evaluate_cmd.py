"""`hexsitl evaluate`: the paper's fitness of a trained policy (folder or ONNX file).

The flight is flown once: the --png figure and the --html 3-D replay are drawn from the flight
the evaluation returns. viser (the view extra) loads only with --html. Beside the gates it shows
the body's optimal fitness on the flown track (`hexsitl.optimal`, the gates of its time-optimal
flight in the same 12 s) and the policy's share of it, solved once and cached in hexsitl's
cache of optima (`hexsitl.optimal.cache`, via `hexsitl.reports.optimum`); --no-optimum skips it.
"""

from __future__ import annotations

import click

from hexsitl.atomic import check_file_target, output_file
from hexsitl.cli.options import PNG, force_option
from hexsitl.cli.progress import emit

HTML = (".html",)


@click.command()
@click.argument("policy", type=click.Path())
@click.option("--track", default=None, help="Track name or path (default: the training track).")
@click.option("--model", "model", default=None, help="Airframe override (default: the policy's).")
@click.option("--crash-means-zero", is_flag=True, help="The public code's rule: a crash scores 0.")
@click.option("--png", type=click.Path(dir_okay=False), default=None,
              help="Plot the flown trajectory (top view, by speed) to this new .png file.")
@click.option("--html", type=click.Path(dir_okay=False), default=None,
              help="Write the flight's 3-D replay (a self-contained page, see `hexsitl view`) to this new "
                   ".html file (needs the view extra).")
@force_option("the --png and --html files")
@click.option("--no-optimum", is_flag=True,
              help="Skip the body's optimal fitness (solved once per body and track, then cached beside the policy).")
@click.option("--json", "as_json", is_flag=True)
def evaluate(policy, track, model, crash_means_zero, png, html, force, no_optimum, as_json):
    """Fly POLICY (a training folder or policy.onnx) for 12 s from the start and count gates."""
    from hexsitl.learning import evaluate as run_eval

    if png:
        check_file_target(png, force=force, suffixes=PNG)  # before the flight
    if html:
        check_file_target(html, force=force, suffixes=HTML)
        from hexsitl.view.deps import require_viser  # the optional view extra, loaded only for --html

        require_viser()  # its absence is said before the flight
    result = run_eval(policy, track, crash_means_zero=crash_means_zero, airframe=model)
    data = result.to_dict()
    if png:
        from hexsitl.tracks.plot import save_track_png

        trk = result.flight.track if result.flight is not None else _track_of(policy, track)
        with output_file(png, force=force, suffixes=PNG) as tmp:
            save_track_png(trk, tmp, trajectory=result.trajectory, speeds=result.speeds, subtitle=_outcome(result),
                           dt=result.dt)
        data["png"] = png
    if html:
        from hexsitl.view.evaluation import write_evaluation_replay  # viser: the view extra

        with output_file(html, force=force, suffixes=HTML) as tmp:
            write_evaluation_replay(result, tmp)
        data["html"] = html
    if not no_optimum and result.flight is not None:
        data["optimum"] = _optimum(policy, result)
    emit(data, as_json, _say)


def _optimum(policy, result) -> dict:
    """The flown body's optimal fitness on the flown track and the policy's gates as a share of it."""
    from hexsitl.reports.optimum import OptimumCache, OptimumMode, body_optimum

    flight = result.flight
    body = flight.airframe
    opt = body_optimum(body.genome, body.propeller.name, flight.track.to_toml(), flight.physics,
                       OptimumCache(), OptimumMode.SOLVE, body.name)
    assert opt is not None  # mode solve always answers
    ratio = opt.ratio(result.gates)
    return {**opt.to_dict(), "physics": flight.physics, "ratio": None if ratio != ratio else round(ratio, 4)}


def _say(d: dict) -> None:
    click.echo(f"gates {d['gates']}  lap time {d['lap_time'] if d['lap_time'] is None else round(d['lap_time'], 2)} s"
               f"  max reward {d['max_reward'] if d['max_reward'] is None else round(d['max_reward'], 2)}  "
               f"crashed {d['crashed']} ({d['crash']})")
    o = d.get("optimum")
    if o is not None:
        if o["fitness"] is None:
            click.echo(f"optimum: none ({o['reason']})")
        else:
            share = "" if o["ratio"] is None else f" = {100 * o['ratio']:.0f} %"
            click.echo(f"{d['gates']} gates{share} of this body's optimum ({o['fitness']}, {o['physics']} physics, "
                       f"{o['source']})")
    for key, what in (("png", "trajectory"), ("html", "3-D replay")):
        if key in d:
            click.echo(f"{what} -> {d[key]}")


def _track_of(policy, track):
    """The Track flown: `track`, else the policy's training track (for a result that carries no flight)."""
    from pathlib import Path

    from hexsitl.env.factory import resolve_inputs
    from hexsitl.learning.artifacts import TRACK

    if track is None:
        p = Path(policy)
        if p.suffix == ".onnx":
            from hexsitl.policy.onnx import OnnxPolicy

            track = OnnxPolicy(p).track
        else:
            track = str(p / TRACK)
    return resolve_inputs("hexacopter", track)[1]


def _outcome(result) -> str:
    """The flight's result in words, for the figure's title."""
    seconds = result.steps * result.dt
    words = {"timeout": "no crash (the 12 s flight ran out)", "finished": "no crash, finished the track",
             "nonfinite": "non-finite state", "none": "no crash"}
    reason = words.get(result.crash, result.crash.replace("_", " "))
    end = f"crashed ({reason})" if result.crashed else reason
    lap = "" if result.lap_time is None else f", lap {result.lap_time:.2f} s"
    return f"{result.gates} gates in {seconds:.2f} s{lap}; {end}"
