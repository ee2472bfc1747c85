"""`hexsitl runs`: inspect evolution runs (also while they run) and take out their best body."""

from __future__ import annotations

import json
from pathlib import Path

import click

from hexsitl.cli.options import force_option

RUN = click.Path(file_okay=False, exists=True, path_type=Path)


@click.group()
def runs():
    """Inspect evolution runs made by `hexsitl evolve`."""


@runs.command()
@click.argument("run_dir", metavar="RUN", type=RUN)
@click.option("--json", "as_json", is_flag=True, help="Print the full summary as JSON.")
@click.option("--timings", is_flag=True, help="Include sessions, hosts and seconds per training.")
def show(run_dir, as_json, timings):
    """Summarise RUN: progress, generations, best body, baseline, fresh-seed re-evaluation."""
    from hexsitl.evolution.results import summarise

    s = summarise(run_dir, timings=timings)
    if as_json:
        click.echo(json.dumps(s, indent=2, sort_keys=True))
        return
    from rich.console import Console
    from rich.table import Table

    cfg, p = s["config"], s["progress"]
    console = Console()
    console.print(f"run       {run_dir}  ({s['status']})")
    optimal = cfg.get("fitness") == "optimal"
    console.print(f"track     {cfg['track']}   mu {cfg['mu']}  lambda {cfg['lambda']}  "
                  f"steps {cfg['steps']:,}  physics {cfg['physics']}  seed {cfg['seed']}"
                  f"  fitness {cfg.get('fitness', 'ppo')}")
    console.print(f"progress  {p['trainings_done']}/{p['trainings_total']} trainings, "
                  f"{p['generations_done']}/{p['generations_total']} generations")
    table = Table("gen", "best", "mean", "diversity", "novelty", "population (best first)")
    for g in s["generations"]:
        table.add_row(str(g["generation"]), f"{g['best_fitness']:g}", f"{g['mean_fitness']:.2f}",
                      f"{g['diversity']:.3f}", _f(g["novelty"]), " ".join(map(str, g["population"])))
    console.print(table)
    unit = "optimal gates" if optimal else "gates"
    if s["best_individual"] is not None:
        console.print(f"best      individual {s['best_individual']}: {s['best_fitness']:g} {unit}")
    console.print(f"baseline  {s['baseline']['name']}: {_f(s['baseline_fitness'], 'g')} {unit}")
    fresh = s["fresh"]
    if fresh["best"]["fitness"] or fresh["baseline"]["fitness"]:
        first = fresh["initial_best"]
        initial = (f", generation-0 best {first['fitness']} (mean {_f(first['mean'], 'g')})"
                   if first["fitness"] else "")
        console.print(f"fresh     best {fresh['best']['fitness']} (mean {_f(fresh['best']['mean'], 'g')}), "
                      f"baseline {fresh['baseline']['fitness']} (mean {_f(fresh['baseline']['mean'], 'g')})"
                      f"{initial} PPO gates")
    failed = [i for i in s["individuals"] if (i.get("optimal") or {}).get("converged") is False]
    if failed:
        console.print(f"unsolved  {len(failed)} bodies (fitness 0): " + "; ".join(
            f"{i['id']} {i['optimal']['reason']}" for i in failed[:3]) + (" ..." if len(failed) > 3 else ""))
    if timings:
        t = s["timings"]
        console.print(f"timings   {t['training_seconds']:.1f} s of training on {', '.join(t['hosts'])}")


@runs.command()
@click.argument("run_dir", metavar="RUN", type=RUN)
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="New folder for the best body's training folder (airframe.toml, model, ...).")
@force_option("the --out folder")
def best(run_dir, out_dir, force):
    """Write RUN's best body and its policy as a training folder (for evaluate, export, sitl)."""
    from hexsitl.evolution.results import export_best

    path = export_best(run_dir, out_dir, force=force)
    click.echo(f"wrote {path} (airframe.toml, policy and normalisation)")


def _f(x, spec: str = ".3f") -> str:
    return "-" if x is None else format(x, spec)
