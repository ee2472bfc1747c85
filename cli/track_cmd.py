"""`hexsitl track`: inspect race tracks, bundled ones by name or track files by path."""

from __future__ import annotations

import json
import math

import click

from hexsitl.atomic import check_file_target, output_file
from hexsitl.cli.options import PNG, force_option
from hexsitl.tracks import list_tracks, load_track, save_track_png


@click.group()
def track():
    """Inspect race tracks (bundled: see `hexsitl track list`)."""


@track.command("list")
def list_cmd():
    """List the bundled tracks."""
    for name in list_tracks():
        click.echo(name)


@track.command()
@click.argument("track_ref", metavar="TRACK")
@click.option("--png", type=click.Path(dir_okay=False),
              help="Also draw the track (top view) to this new .png file.")
@force_option("the --png file")
@click.option("--json", "as_json", is_flag=True, help="Print the track as JSON instead of a summary.")
def show(track_ref, png, force, as_json):
    """Summarise TRACK (a bundled track name or a track file's path)."""
    if png is not None:
        check_file_target(png, force=force, suffixes=PNG)
    t = load_track(track_ref)
    if png is not None:
        with output_file(png, force=force, suffixes=PNG) as tmp:
            save_track_png(t, tmp)
    if as_json:
        info = {**t.to_dict(), "n_gates": t.n_gates, "length": t.length, "png": str(png) if png else None}
        click.echo(json.dumps(info, indent=2))
        return
    lo, hi = t.bounds_min, t.bounds_max
    click.echo(f"track   {t.name}")
    click.echo(f"gates   {t.n_gates}, {'looping' if t.loop else 'not looping'}")
    click.echo("bounds  " + "  ".join(f"{a} [{lo[k]:g}, {hi[k]:g}]" for k, a in enumerate("xyz")) + " m (NED)")
    click.echo(f"start   {_vec(t.start_position)} m, yaw {_yaw(t.start_yaw)}")
    click.echo(f"length  {t.length:.2f} m gate to gate{' (closed loop)' if t.loop else ''}")
    for i, g in enumerate(t.gates):
        click.echo(f"  gate {i:>2}  {_vec(g.position)} m  yaw {_yaw(g.yaw)}  size {g.size:g} m")
    if png is not None:
        click.echo(f"wrote {png}")


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


def _yaw(yaw: float) -> str:
    return f"{yaw:+.4f} rad ({math.degrees(yaw):+.0f} deg)"
