"""`hexsitl view`: a self-contained 3-D HTML replay of a run's evaluation flight or of a flight log."""

from __future__ import annotations

from pathlib import Path

import click

from hexsitl.atomic import check_file_target, output_file
from hexsitl.cli.options import Finite, force_option
from hexsitl.cli.progress import emit

HTML = (".html",)


@click.command()
@click.argument("source", type=click.Path(exists=True))
@click.option("--out", type=click.Path(dir_okay=False), default="replay.html", show_default=True,
              help="The .html file to write.")
@click.option("--track", default=None,
              help="Track name or path (a run: default its training track; a flight log: default none, "
                   "a box around the flight).")
@click.option("--model", "model", default=None,
              help="Airframe (a run: default the policy's; a flight log: default hexacopter).")
@click.option("--optimal", type=click.Path(exists=True, dir_okay=False), default=None,
              help="A second trajectory to draw beside the flight: .npz with 'times' (K,) and 'positions' "
                   "(K, 3) NED, or a .csv with columns t,x,y,z.")
@click.option("--fps", type=Finite(min=1.0, max=200.0), default=25.0, show_default=True,
              help="Frames per second of flight time in the replay.")
@force_option("the --out file")
@click.option("--json", "as_json", is_flag=True)
def view(source, out, track, model, optimal, fps, force, as_json):
    """Write a 3-D replay of SOURCE: a run (training folder or policy .onnx, flown as `hexsitl evaluate`
    flies it) or a flight log (a ULog .ulg or the SITL's JSON-lines log)."""
    from hexsitl.view.replay import write_replay
    from hexsitl.view.sources import read_optimal, replay_inputs

    check_file_target(out, force=force, suffixes=HTML)  # before the flight
    inputs = replay_inputs(Path(source), track=track, model=model)
    second = read_optimal(optimal) if optimal else None
    with output_file(out, force=force, suffixes=HTML) as tmp:
        write_replay(inputs.flight, inputs.airframe, inputs.track, tmp, optimal=second, fps=fps,
                     title=inputs.title)
    data = {"out": str(out), "duration": round(inputs.flight.duration, 3), "frames": inputs.frames(fps),
            "source": inputs.kind}
    emit(data, as_json, lambda d: click.echo(f"{d['out']}: {d['frames']} frames, {d['duration']} s of "
                                             f"flight ({d['source']})"))
