"""`hexsitl hover`: the static hover test of one body, or its pass rate over random genomes."""

from __future__ import annotations

import json
import math

import click

from hexsitl.models.genome import MAX_ARMS, MIN_ARMS

MODES = ("free", "level", "reference")


@click.command()
@click.argument("model", required=False)
@click.option("--mode", type=click.Choice(MODES), default=None,
              help="free: any attitude (default); level: force straight up; reference: the paper's test.")
@click.option("--random", "n_random", type=click.IntRange(min=1), default=None, metavar="N",
              help="Instead of MODEL, test N uniformly random genomes and report the pass fraction.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the random genomes.")
@click.option("--reference", is_flag=True, help="Same as --mode reference.")
@click.option("--arms", "n_arms", type=click.IntRange(MIN_ARMS, MAX_ARMS), default=6, show_default=True,
              help=f"Arms of the random genomes ({MIN_ARMS} to {MAX_ARMS}).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
def hover(model, mode, n_random, seed, reference, n_arms, as_json):
    """Can MODEL hover? MODEL is a bundled airframe name or an airframe TOML path."""
    from hexsitl.models.airframe import Airframe
    from hexsitl.models.hover import hover as hover_test
    from hexsitl.models.hover import hover_pass_rate

    if reference and mode not in (None, "reference"):
        raise click.UsageError(f"--reference contradicts --mode {mode}")
    mode = "reference" if reference else (mode or "free")
    if (model is None) == (n_random is None):
        raise click.UsageError("give either MODEL or --random N")
    if n_random is not None:
        stats = hover_pass_rate(n_random, seed, mode, n_arms)
        if as_json:
            click.echo(json.dumps(stats, indent=2))
        else:
            click.echo(f"{stats['passed']}/{stats['n']} random {n_arms}-arm genomes pass the {mode} hover "
                       f"test ({100 * stats['pass_fraction']:.1f} %), seed {seed}, {stats['seconds']:.2f} s "
                       f"({1e3 * stats['seconds'] / stats['n']:.2f} ms per body)")
        return
    body = Airframe.load(model)
    result = hover_test(body, mode)
    if as_json:
        click.echo(json.dumps({"airframe": body.name, "n_rotors": body.n_rotors, **result.to_dict()}, indent=2))
        return
    roll, pitch, yaw = (math.degrees(v) for v in result.euler)
    rows = [
        ("body", f"{body.name} ({body.n_rotors} rotors, {result.mass:.3f} kg in this mode's model)"),
        ("mode", mode),
        ("feasible", "yes" if result.feasible else "no"),
        ("thrust/weight", f"{result.thrust_to_weight:.3f} (torque-balanced maximum)"),
    ]
    if result.feasible:
        margin = ", ".join(f"{k} {v:.3f}" for k, v in result.margin.items())
        rows += [
            ("hover command", " ".join(f"{v:.4f}" for v in result.u)),
            ("attitude", f"roll {roll:+.2f} deg, pitch {pitch:+.2f} deg, yaw {yaw:+.0f} deg"),
            ("quaternion", "(" + ", ".join(f"{v:.4f}" for v in result.attitude) + ") w x y z, body to NED"),
            ("force dir.", "(" + ", ".join(f"{v:+.4f}" for v in result.force_direction) + ") body FRD"),
            ("margin", f"{margin} N m"),
            ("input cost", f"{result.input_cost:.5f} (u.u)"),
        ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        click.echo(f"{key:<{width}}  {value}")
