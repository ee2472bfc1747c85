"""`hexsitl export mjcf MODEL --out body.xml`: a body as a MuJoCo (MJCF) model, optionally with a track's gates."""

from __future__ import annotations

import click

from hexsitl.cli.options import force_option


@click.command("mjcf")
@click.argument("model", metavar="MODEL")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="Output MJCF file (.xml).")
@force_option("the --out file")
@click.option("--physics", default=None, metavar="paper|realistic",
              help="Which of hexsitl's physics the model reproduces [default: the run's or policy's, else realistic].")
@click.option("--track", default=None, metavar="TRACK",
              help="Add this track's gates (bundled name or TOML path) and a 'start' keyframe.")
@click.option("--substeps", type=click.IntRange(min=1), default=None,
              help="MuJoCo steps per 0.01 s control step (timestep dt / substeps) [default: 1].")
@click.option("--floor/--no-floor", default=None, help="Add a ground plane at z = 0 [default: with --track].")
def mjcf_cmd(model, out, force, physics, track, substeps, floor):
    """Export MODEL (airframe name or TOML, training folder, or .onnx policy) as MuJoCo MJCF XML."""
    from dataclasses import replace

    from hexsitl.atomic import check_file_target, output_file
    from hexsitl.exporters.mjcf import MjcfConfig, body_source, export_mjcf
    from hexsitl.models.dynamics import Physics, PhysicsConfig

    check_file_target(out, force=force, suffixes=(".xml",))
    chosen = Physics.parse(physics) if physics is not None else None  # unknown name: one-line error
    airframe, phys = body_source(model)
    if phys is None or (chosen is not None and chosen is not phys.physics):
        phys = PhysicsConfig(physics=chosen or Physics.REALISTIC)
    if substeps is not None:
        phys = replace(phys, substeps=substeps)
    with output_file(out, force=force, suffixes=(".xml",)) as tmp:
        result = export_mjcf(airframe, tmp, MjcfConfig(physics=phys, track=track, floor=floor))
    for warning in result.warnings:
        click.echo(f"warning: {warning}", err=True)
    extra = f", track {track}" if track else ""
    click.echo(f"wrote {out} ({airframe.n_rotors} rotors, {phys.physics.value} physics{extra})")
