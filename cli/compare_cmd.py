"""`hexsitl compare`: train designs K times on several tasks (resumable), report them against the hexacopter."""

from __future__ import annotations

from pathlib import Path

import click

from hexsitl import layout
from hexsitl.cli.options import Finite, force_option, start_new
from hexsitl.cli.progress import TrainingsBar
from hexsitl.errors import ConfigError

#: --set names a comparison accepts besides train_options.NAME
SET_FIELDS = ("crash_means_zero", "dynamics_window")


def _split(values) -> list[str]:
    return [v.strip() for item in values for v in item.split(",") if v.strip()]


class _Display(TrainingsBar):
    """The comparison's bar: the training just recorded."""

    def describe(self, p) -> str:
        label = "comparison" if p.key is None else f"{p.task}: {p.key}"
        return f"{label:<32}"


@click.command()
@click.option("--designs", multiple=True, metavar="[LABEL=]RUN_OR_MODEL",
              help="Designs (repeatable or comma-separated): an evolution run folder (its best body), "
                   "a training folder, an airframe file or name. The baseline is always included.")
@click.option("--tasks", default="circle,slalom,shuttlerun,figure8", show_default=True,
              help="Comma-separated tracks (bundled names or track files).")
@click.option("--repeats", type=click.IntRange(1), default=3, show_default=True,
              help="Trainings per design and task.")
@click.option("--steps", type=click.IntRange(1), default=1_000_000, show_default=True,
              help="PPO env steps per training.")
@click.option("--physics", type=click.Choice(["realistic", "paper"]), default="realistic", show_default=True)
@click.option("--threads", type=click.IntRange(1), default=1, show_default=True, help="Threads of every training.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True, help="Comparison seed.")
@click.option("--baseline", default="hexacopter", show_default=True, metavar="[LABEL=]MODEL",
              help="The design every other one is tested against.")
@click.option("--evaluator", metavar="MODULE:FUNCTION", help="Plugin trainer (default: real PPO + 12 s rollout).")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE",
              help="train_options.NAME=VALUE (TrainConfig fields), crash_means_zero, dynamics_window.")
@click.option("--backend", type=click.Choice(["local", "ray", "inline"]), default="local", show_default=True)
@click.option("--workers", type=click.IntRange(0), default=0, help="Local trainings at once (0: cores/threads).")
@click.option("--address", metavar="ADDR", help="Ray cluster address (with --backend ray).")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), help="New comparison folder.")
@force_option("the --out folder (a comparison or anything else)")
@click.option("--resume", "resume_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Continue (or re-report) the comparison in this folder.")
@click.option("--alpha", type=Finite(0, 1, min_open=True, max_open=True), default=0.05, show_default=True,
              help="Significance level of the verdicts (Holm-adjusted).")
@click.option("--optimal", "optimal", type=click.Choice(["off", "cached", "solve"]), default="cached",
              show_default=True, help="Each design's optimal fitness per task beside its gates: cached values only "
              "(hexsitl's cache of optima), solve the missing ones (designs x tasks solves) and cache them, or off.")
@click.option("--quiet", is_flag=True, help="No progress display.")
def compare(designs, tasks, repeats, steps, physics, threads, seed, baseline, evaluator, sets, backend, workers,
            address, out, force, resume_dir, alpha, optimal, quiet):
    """Train every design K times on every task and compare them with the standard hexacopter.

    Writes OUT/report/: radar plots of max and median fitness, box plots of fitness, lap time and
    max reward, and a Mann-Whitney U table (index.html, comparison.csv/.json).
    Stop at any time (Ctrl-C, kill); continue with --resume OUT.
    """
    from hexsitl.cli.evolve_cmd import _parse_set
    from hexsitl.evolution.config import DEFAULT_EVALUATOR, ExecutionConfig
    from hexsitl.reports.compare import run_compare, start_compare
    from hexsitl.reports.compare_config import build_config
    from hexsitl.reports.compare_report import write_compare_report

    if (out is None) == (resume_dir is None):
        raise ConfigError("give exactly one of --out DIR (a new comparison) or --resume DIR")
    ctx = click.get_current_context()
    execution = ExecutionConfig(backend=backend, workers=workers, address=address)
    if resume_dir is not None:
        if force:
            raise ConfigError("--force replaces an --out folder; "
                              "a --resume continues a comparison and replaces nothing")
        fixed = [f"--{n}" if n != "sets" else "--set" for n in ("designs", "tasks", "repeats", "steps", "physics",
                                                                  "threads", "seed", "baseline", "evaluator", "sets")
                 if ctx.get_parameter_source(n) is not click.core.ParameterSource.DEFAULT]
        if fixed:
            raise ConfigError(f"{', '.join(fixed)} cannot change on --resume (saved in {resume_dir}/compare.toml)")
        folder = resume_dir
    else:
        extra = _parse_set(sets)
        unknown = set(extra) - {"train_options", *SET_FIELDS}
        if unknown:
            raise ConfigError(f"--set cannot set {', '.join(sorted(unknown))}; allowed: train_options.NAME, "
                              + ", ".join(SET_FIELDS))
        names = _split(designs)
        if not names:
            raise ConfigError("give the designs to compare with --designs")
        config = build_config(names, baseline, tasks=tuple(_split([tasks])), repeats=repeats, steps=steps,
                              physics=physics, threads=threads, seed=seed,
                              evaluator=evaluator or DEFAULT_EVALUATOR, **extra)
        start_new(out, force, lambda folder: start_compare(folder, config), "a comparison", layout.COMPARE_CONFIG)
        folder = out
    display = _Display(not quiet)
    try:
        run_compare(folder, execution, display)
    except KeyboardInterrupt:
        display.stop()
        click.echo(f"interrupted; continue with: hexsitl compare --resume {folder}", err=True)
        raise click.exceptions.Abort() from None
    finally:
        display.stop()
    files = write_compare_report(folder, alpha=alpha, optimal=optimal)
    import json

    data = json.loads(files.data.read_text())
    rows, limits = data["rows"], {(r["task"], r["design"]): r for r in data.get("limits", [])}
    for r in rows:
        p = "-" if r["test"]["p"] is None else f"{r['test']['p']:.3g}"
        lim = limits.get((r["task"], r["design"])) or {}
        opt = (f"  optimum {lim['optimal_fitness']} (median {lim['median_ratio']:.0%})"
               if lim.get("optimal_fitness") is not None and lim.get("median_ratio") is not None else "")
        click.echo(f"{r['task']:<12} {r['design']:<20} median {_g(r['median'])} vs {_g(r['baseline_median'])}  "
                   f"U {_g(r['test']['u'])}  p {p}  {r['verdict']}{opt}")
    click.echo(f"report     {files.html}")


def _g(x) -> str:
    return "-" if x is None else f"{x:g}"
