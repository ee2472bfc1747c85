"""`hexsitl evolve`: start or resume an evolution run, with a live progress display."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from hexsitl.cli.options import force_option, start_new
from hexsitl.cli.progress import TrainingsBar
from hexsitl.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

# CLI option -> EvolutionConfig field, for the options that change a run's result
RESULT_OPTIONS = {"track": "track", "mu": "mu", "lambda_": "lambda_", "generations": "generations",
                  "steps": "steps", "physics": "physics", "threads": "threads", "seed": "seed",
                  "fresh_seeds": "fresh_seeds", "evaluator": "evaluator", "hover_test": "hover_test",
                  "inherit": "inherit", "inherit_steps": "inherit_steps", "repeats": "repeats",
                  "init": "init", "fitness": "fitness"}


def _parse_set(items) -> dict:
    """--set NAME=VALUE pairs (VALUE read as TOML, else as a string); train_options.X nests."""
    out: dict = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--set expects NAME=VALUE, got {item!r}")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        name = name.strip()
        if name.startswith("train_options."):
            out.setdefault("train_options", {})[name.split(".", 1)[1]] = value
        else:
            out[name] = value
    return out


def _build_config(preset, config_file, options: dict, sets: dict):
    from hexsitl.evolution.config import EvolutionConfig

    if config_file is not None:
        if preset is not None:
            raise ConfigError("give --preset or --config, not both")
        base = EvolutionConfig.load(config_file)
    else:
        # the fitness goes through the preset: fitness optimal brings its verdict defaults (K >= 10)
        given = {**sets, **{RESULT_OPTIONS[k]: v for k, v in options.items() if v is not None}}
        base = EvolutionConfig.preset_config(
            preset or "quick", fitness=given.get("fitness"),
            **{k: given[k] for k in ("fresh_seeds", "fresh_initial_best") if k in given})
    overrides = {RESULT_OPTIONS[k]: v for k, v in options.items() if v is not None}
    if "train_options" in sets:
        sets["train_options"] = {**base.train_options_dict, **sets["train_options"]}
    return base.replace(**sets, **overrides)


class EvolutionDisplay(TrainingsBar):
    """The evolution's bar: generation, best and mean fitness, ETA."""

    def describe(self, p) -> str:
        fit = ("best -  mean -" if p.best_fitness is None
               else f"best {p.best_fitness:g}  mean {p.mean_fitness:.2f}")
        stage = {"initial": "initial population", "fresh": "fresh-seed retraining",
                 "finished": "finished"}.get(p.phase, f"generation {p.generation}/{p.generations}")
        return f"{stage:<22} {fit}"


@click.command()
@click.option("--task", "--track", "track", metavar="TRACK", help="Race track: a bundled name or a track file.")
@click.option("--preset", type=click.Choice(["quick", "lab", "paper", "optimal"]),
              help="Starting configuration (default quick; lab: one task on one machine in under 2 hours; "
                   "optimal: fitness optimal, 8 + 8 bodies for 20 generations, 10 PPO verdict seeds).")
@click.option("--fitness", type=click.Choice(["ppo", "optimal"]),
              help="A body's fitness in the search: ppo (the paper: one PPO training's gates; default) or "
                   "optimal (gates of its time-optimal flight, no training).")
@click.option("--config", "config_file", type=click.Path(dir_okay=False, exists=True, path_type=Path),
              help="An evolution config TOML to start from.")
@click.option("--mu", type=click.IntRange(1), help="Parents per generation.")
@click.option("--lambda", "lambda_", type=click.IntRange(1), help="Offspring per generation.")
@click.option("--generations", type=click.IntRange(0), help="Generations after the initial population.")
@click.option("--steps", type=click.IntRange(1), help="PPO environment steps per training.")
@click.option("--physics", type=click.Choice(["realistic", "paper"]), help="Training physics.")
@click.option("--threads", type=click.IntRange(1), help="Threads of every training (fixed per run).")
@click.option("--seed", type=click.IntRange(0), help="Run seed.")
@click.option("--fresh-seeds", "--verdict-repeats", "fresh_seeds", type=click.IntRange(0),
              help="Final cold PPO retrainings (fresh seeds) of best and baseline: the verdict's K "
                   "(default 3; 10 with --fitness optimal).")
@click.option("--inherit/--no-inherit", default=None,
              help="Warm-start inheritance: offspring start PPO from their parent's policy (not in the paper).")
@click.option("--inherit-steps", type=click.IntRange(1), help="PPO steps of a warm-started offspring.")
@click.option("--repeats", type=click.IntRange(1), help="Trainings per body; fitness = their mean gates.")
@click.option("--init", "init", metavar="random|around:AIRFRAME",
              help="Initial population: random bodies (the paper) or mutants of an airframe.")
@click.option("--evaluator", metavar="MODULE:FUNCTION",
              help="Plugin: evaluate an IndividualTask (default: real PPO training + 12 s rollout).")
@click.option("--hover-test", metavar="MODULE:FUNCTION", help="Plugin: the hover-feasibility test.")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE",
              help="Any other config field (e.g. mutation_sigma=0.1, train_options.n_envs=256).")
@click.option("--backend", type=click.Choice(["local", "ray", "inline"]), default="local", show_default=True,
              help="Where trainings run.")
@click.option("--workers", type=click.IntRange(0), default=0, help="Local trainings at once (0: cores/threads).")
@click.option("--address", metavar="ADDR", help="Ray cluster address (with --backend ray).")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), help="New run folder.")
@force_option("the --out folder (a run or anything else)")
@click.option("--resume", "resume_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Continue the run in this folder.")
@click.option("--quiet", is_flag=True, help="No progress display.")
def evolve(track, preset, fitness, config_file, mu, lambda_, generations, steps, physics, threads, seed,
           fresh_seeds, inherit, inherit_steps, repeats, init, evaluator, hover_test, sets, backend,
           workers, address, out, force, resume_dir, quiet):
    """Evolve bodies for a track: (mu + lambda) ES, each body learning its controller with PPO
    (or, with --fitness optimal, scored by its time-optimal flight and PPO-trained only for the verdict).

    Start with --out RUN; continue a stopped run (Ctrl-C, kill, crash) with --resume RUN.
    """
    from hexsitl.evolution.config import ExecutionConfig
    from hexsitl.evolution.results import summarise
    from hexsitl.evolution.runner import run, start_run

    options = dict(track=track, mu=mu, lambda_=lambda_, generations=generations, steps=steps,
                   physics=physics, threads=threads, seed=seed, fresh_seeds=fresh_seeds,
                   inherit=inherit, inherit_steps=inherit_steps, repeats=repeats, init=init,
                   evaluator=evaluator, hover_test=hover_test, fitness=fitness)
    if (out is None) == (resume_dir is None):
        raise ConfigError("give exactly one of --out RUN (a new run) or --resume RUN")
    execution = ExecutionConfig(backend=backend, workers=workers, address=address)
    if resume_dir is not None:
        if force:
            raise ConfigError("--force replaces an --out folder; a --resume continues a run and replaces nothing")
        fixed = [f"--{k.rstrip('_').replace('_', '-')}" for k, v in options.items() if v is not None]
        fixed += ["--preset"] * (preset is not None) + ["--config"] * (config_file is not None)
        fixed += ["--set"] * bool(sets)
        if fixed:
            raise ConfigError(f"{', '.join(fixed)} cannot change on --resume (saved with the run)")
        run_dir = resume_dir
    else:
        config = _build_config(preset, config_file, options, _parse_set(sets))
        start_new(out, force, lambda folder: start_run(folder, config).close(), "a run")
        run_dir = out
    display = EvolutionDisplay(not quiet)
    try:
        run(run_dir, execution, display)
    except KeyboardInterrupt:
        display.stop()
        click.echo(f"interrupted; continue with: hexsitl evolve --resume {run_dir}", err=True)
        raise click.exceptions.Abort() from None  # main() exits with status 130
    finally:
        display.stop()
    s = summarise(run_dir)
    fresh = s["fresh"]
    click.echo(f"run        {run_dir}")
    unit = "optimal gates" if s["config"].get("fitness") == "optimal" else "gates"
    click.echo(f"best       individual {s['best_individual']}: {s['best_fitness']:g} {unit} "
               f"(baseline {_g(s['baseline_fitness'])})")
    if fresh["seeds"]:
        first = fresh["initial_best"]
        initial = (f", generation-0 best {_g(first['mean'])}" if first["fitness"] else "")
        click.echo(f"fresh      best {_g(fresh['best']['mean'])}, baseline {_g(fresh['baseline']['mean'])}"
                   f"{initial} gates (mean of {len(fresh['seeds'])} cold retrainings with fresh seeds)")
    click.echo(f"details    hexsitl runs show {run_dir}")


def _g(x) -> str:
    return "-" if x is None else f"{x:g}"
