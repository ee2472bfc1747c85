"""`hexsitl airframe`: inspect airframes (bundled ones by name, airframe TOML files by path)."""

from __future__ import annotations

import json
import math

import click
import numpy as np

from hexsitl.atomic import check_file_target, output_file
from hexsitl.cli.options import PNG, force_option
from hexsitl.models.airframe import Airframe
from hexsitl.models.hover import hover as hover_test


@click.group()
def airframe():
    """Inspect airframes (bundled: hexacopter, quadcopter, tilted)."""


@airframe.command()
@click.argument("model", metavar="MODEL")
@click.option("--png", type=click.Path(dir_okay=False),
              help="Also draw the body (top and isometric views) to this new .png file.")
@force_option("the --png file")
@click.option("--json", "as_json", is_flag=True, help="Print the description as JSON instead of a summary.")
@click.option("--allow-collisions", is_flag=True, help="Load a file even if its motor boxes collide.")
def show(model, png, force, as_json, allow_collisions):
    """Describe MODEL (a bundled airframe name or a path to an airframe TOML file):
    mass, CG, inertia, hover command, thrust-to-weight and motor collisions."""
    if png is not None:
        check_file_target(png, force=force, suffixes=PNG)
    body = Airframe.load(model, allow_collisions=True if allow_collisions else None)
    hover = hover_test(body)
    if png is not None:
        from hexsitl.models.plot import describe, save_airframe_png

        with output_file(png, force=force, suffixes=PNG) as tmp:
            save_airframe_png(body, tmp, title=f"{describe(body)}\n{_hover_line(hover)}")
    if as_json:
        click.echo(json.dumps(_summary(body, hover, png), indent=2))
        return
    _print_summary(body, hover)
    if png is not None:
        click.echo(f"wrote {png}")


def _summary(body: Airframe, hover, png) -> dict:
    return {
        "name": body.name,
        "propeller": body.propeller.name,
        "n_rotors": body.n_rotors,
        "mass": body.mass,
        "cg": body.cg.tolist(),
        "inertia": body.inertia.tolist(),
        "hover": hover.to_dict(),
        "thrust_to_weight": float(hover.thrust_to_weight),
        "collisions": [list(pair) for pair in body.collisions],
        "genome": body.genome.tolist(),
        "motor_positions": body.motor_positions.tolist(),
        "motor_axes": body.motor_axes.tolist(),
        "spin": body.spin.tolist(),
        "png": str(png) if png is not None else None,
    }


def _hover_line(hover) -> str:
    roll, pitch, _ = (math.degrees(a) for a in hover.euler)
    return (f"hover {'feasible' if hover.feasible else 'NOT feasible'} ({hover.mode.value} attitude) at "
            f"roll {_r(roll):+.2f} deg, pitch {_r(pitch):+.2f} deg, thrust-to-weight {hover.thrust_to_weight:.2f}")


def _print_summary(body: Airframe, hover) -> None:
    echo = click.echo
    echo(f"airframe    {body.name}: {body.n_rotors} rotors, {body.propeller.name} propellers")
    echo(f"mass        {body.mass:.4f} kg")
    echo(f"cg          ({', '.join(f'{_r(1000 * c):+.2f}' for c in body.cg)}) mm, body FRD from the core centre")
    echo("inertia     kg m^2 about the CG (body axes, no clamp)")
    for row in body.inertia:
        echo("            [" + "  ".join(f"{v:+.4e}" for v in row) + "]")
    echo(f"hover       {_hover_line(hover)[6:]}")
    echo("hover U*    [" + ", ".join(f"{v:.4f}" for v in np.asarray(hover.u, dtype=float)) + "]")
    echo(f"thrust/wt   {hover.thrust_to_weight:.3f} (torque-balanced maximum)")
    echo("margin      " + ", ".join(f"{k} {v:.3f}" for k, v in hover.margin.items()) + " N m at hover")
    pairs = ", ".join(f"{i}-{j}" for i, j in body.collisions)
    echo(f"collisions  {pairs if pairs else 'none'}")
    echo(f"{'arms':<12}{'l [m]':>6}" + "".join(f"  {n:>7}" for n in ("psi_a", "theta_a", "psi_m", "theta_m"))
         + "  spin   (angles in deg)")
    for i, row in enumerate(body.genome):
        angles = "".join(f"  {math.degrees(a):+7.2f}" for a in row[1:5])
        echo(f"{i:>4}{'':8}{row[0]:6.4f}{angles}  {'cw' if row[5] > 0.5 else 'ccw'}")


def _r(value: float) -> float:
    """Rounded to 2 decimals without a negative zero (so -1e-17 prints as +0.00)."""
    return round(float(value), 2) + 0.0
