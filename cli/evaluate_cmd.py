"""`hexsitl evaluate`: the paper's fitness of a trained policy (folder or ONNX file)."""

from __future__ import annotations

import click

from hexsitl.cli.progress import emit


@click.command()
@click.argument("policy", type=click.Path())
@click.option("--track", default=None, help="Track name or path (default: the training track).")
@click.option("--model", "model", default=None, help="Airframe override (default: the policy's).")
@click.option("--crash-means-zero", is_flag=True, help="The public code's rule: a crash scores 0.")
@click.option("--png", type=click.Path(), default=None, help="Plot the flown trajectory (top view, by speed).")
@click.option("--json", "as_json", is_flag=True)
def evaluate(policy, track, model, crash_means_zero, png, as_json):
    """Fly POLICY (a training folder or policy.onnx) for 12 s from the start and count gates."""
    from hexsitl.learning import evaluate as run_eval

    result = run_eval(policy, track, crash_means_zero=crash_means_zero, airframe=model)
    data = result.to_dict()
    if png:
        from hexsitl.env.factory import resolve_inputs
        from hexsitl.learning.artifacts import TRACK
        from hexsitl.tracks.plot import save_track_png
        from pathlib import Path

        trk = track
        if trk is None:
            p = Path(policy)
            if p.suffix == ".onnx":
                from hexsitl.exporters.onnx_policy import OnnxPolicy

                trk = OnnxPolicy(p).track
            else:
                trk = str(p / TRACK)
        _, trk = resolve_inputs("hexacopter", trk)
        save_track_png(trk, png, trajectory=result.trajectory, speeds=result.speeds)
        data["png"] = png
    emit(data, as_json, lambda d: click.echo(
        f"gates {d['gates']}  lap time {d['lap_time'] if d['lap_time'] is None else round(d['lap_time'], 2)} s  "
        f"max reward {d['max_reward'] if d['max_reward'] is None else round(d['max_reward'], 2)}  "
        f"crashed {d['crashed']} ({d['crash']})"))
