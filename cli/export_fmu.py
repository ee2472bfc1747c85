"""`hexsitl export fmu MODEL --out body.fmu`: an FMI 2.0 FMU of a body's flight dynamics."""

from __future__ import annotations

import click

from hexsitl.atomic import check_file_target, output_file
from hexsitl.cli.options import STEP_SECONDS, SUBSTEPS, force_option


@click.command("fmu")
@click.argument("model", metavar="MODEL")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Output .fmu file.")
@force_option("the --out file")
@click.option("--physics", type=click.Choice(["realistic", "paper"]), default="realistic",
              show_default=True, help="Which of hexsitl's physics the FMU simulates.")
@click.option("--kind", type=click.Choice(["cs", "me", "both"]), default="cs", show_default=True,
              help="Co-Simulation, Model Exchange, or both interfaces in one FMU.")
@click.option("--dt", type=STEP_SECONDS, default=0.01, show_default=True,
              help="Internal (Co-Simulation) step in s; communication steps must be multiples of it.")
@click.option("--substeps", type=SUBSTEPS, default=1, show_default=True, help="Integrator steps per dt.")
@click.option("--inertia-clamp/--no-inertia-clamp", default=None,
              help="The public code's 0.01 kg m^2 inertia floor (default: on for paper, off for realistic).")
@click.option("--identifier", default=None, help="modelIdentifier (C identifier); default hexsitl_<name>.")
def fmu_cmd(model, out, force, physics, kind, dt, substeps, inertia_clamp, identifier):
    """Export MODEL (airframe name or TOML path) as an FMI 2.0 FMU, compiled with gcc."""
    from hexsitl.exporters.fmu import FmuConfig, export_fmu
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.dynamics import PhysicsConfig

    phys = PhysicsConfig(physics=physics, dt=dt, substeps=substeps, inertia_clamp=inertia_clamp)
    config = FmuConfig(kind=kind, physics=phys, model_identifier=identifier)
    check_file_target(out, force=force, suffixes=(".fmu",))
    body = Airframe.load(model)
    with output_file(out, force=force, suffixes=(".fmu",)) as tmp:
        result = export_fmu(body, tmp, config)
    for warning in result.warnings:
        click.echo(f"warning: {warning}", err=True)
    click.echo(f"wrote {out} ({result.model_identifier}, {kind}, {physics} physics, "
               f"{len(result.variables)} variables)")
