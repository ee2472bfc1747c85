"""`hexsitl export px4 MODEL --out body.params`: PX4 control-allocation parameters of a body."""

from __future__ import annotations

import click

from hexsitl.atomic import check_file_target, output_file


@click.command("px4")
@click.argument("model", metavar="MODEL")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Output file (QGroundControl .params, or a PX4 airframe script with --format script).")
@click.option("--format", "fmt", type=click.Choice(["params", "script"]), default="params",
              show_default=True, help="params: QGC parameter file; script: `param set-default` lines.")
@click.option("--vehicle-id", type=click.IntRange(1, 255), default=1, show_default=True,
              help="MAVLink system id written in the .params file (QGC requires it to match).")
@click.option("--force", is_flag=True, help="Write the file even if it exists or the body cannot hover.")
def px4_cmd(model, out, fmt, vehicle_id, force):
    """Write CA_AIRFRAME, CA_ROTOR_COUNT and CA_ROTORn_* for MODEL (airframe name or TOML path)."""
    from hexsitl.exporters.px4 import Px4Config, export_px4
    from hexsitl.models.airframe import Airframe

    config = Px4Config(format=fmt, vehicle_id=vehicle_id, force=force)
    check_file_target(out, force=force)
    body = Airframe.load(model)
    with output_file(out, force=force) as tmp:
        result = export_px4(body, tmp, config)
    for warning in result.warnings:
        click.echo(f"warning: {warning}", err=True)
    n = sum(1 for p in result.params if p.name.endswith("_PX"))
    click.echo(f"wrote {out} ({n} rotors, {len(result.params)} parameters)")
