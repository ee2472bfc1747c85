"""`hexsitl train`: learn a body's racing controller with PPO."""

from __future__ import annotations

import time

import click

from hexsitl.atomic import output_folder
from hexsitl.cli.options import SEED, Finite, force_option
from hexsitl.cli.progress import emit, training_progress
from hexsitl.learning.config import TrainConfig
from hexsitl.learning.recipes import DEFAULT_RECIPE, RECIPES

DEFAULTS = TrainConfig()


class Threads(click.ParamType):
    """A positive whole number of torch threads, or "auto"."""

    name = "N|auto"

    def convert(self, value, param, ctx):
        if isinstance(value, int) and not isinstance(value, bool) and value >= 1:
            return value
        text = str(value).strip().lower()
        if text == "auto":
            return "auto"
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n < 1:
            self.fail(f"{value!r} is neither a whole number >= 1 nor 'auto'.", param, ctx)
        return n


@click.command()
@click.option("--model", "model", default="hexacopter", show_default=True, help="Airframe name or TOML path.")
@click.option("--track", default="circle", show_default=True, help="Track name or TOML path.")
@click.option("--steps", type=click.IntRange(min=1), default=None,
              help="Env-step budget (reproducible; rounded up to whole rollouts). "
                   f"Default {DEFAULTS.steps:,} unless --minutes is given.")
@click.option("--minutes", type=Finite(min=0, min_open=True), default=None,
              help="Wall-clock budget (NOT reproducible to the step).")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--physics", type=click.Choice(["realistic", "paper"]), default="realistic", show_default=True)
@click.option("--recipe", type=click.Choice(list(RECIPES)), default=DEFAULT_RECIPE, show_default=True,
              help="Named set of training settings (docs/learning.md, \"Recipes\"); the options below "
                   "override it.")
@click.option("--threads", type=Threads(), default="auto", show_default=True,
              help="torch threads, or auto: the cores free at the start, 1 on a busy machine, at most 2.")
@click.option("--n-envs", type=click.IntRange(min=1), default=None, help=f"Parallel envs (default {DEFAULTS.n_envs}).")
@click.option("--n-steps", type=click.IntRange(min=1), default=None,
              help=f"Rollout length per env (default {DEFAULTS.n_steps}).")
@click.option("--batch-size", type=click.IntRange(min=2), default=None,
              help=f"PPO minibatch (default {DEFAULTS.batch_size}; must divide n-envs x n-steps).")
@click.option("--epochs", type=click.IntRange(min=1), default=None,
              help=f"PPO epochs per update (default {DEFAULTS.n_epochs}).")
@click.option("--keep-best-every", type=click.IntRange(min=1), default=None, metavar="STEPS",
              help="Evaluate the 12 s fitness every STEPS env steps and save the best policy seen "
                   "(default: the recipe's; paper saves the final policy, as the paper did).")
@click.option("--tensorboard", type=click.Path(file_okay=False), default=None, help="TensorBoard log folder.")
@click.option("--out", "out_dir", type=click.Path(), required=True,
              help="New training folder to write (written in full at the end, or not at all).")
@force_option("the --out folder")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--progress/--no-progress", default=True, help="Show a progress bar.")
def train(model, track, steps, minutes, seed, physics, recipe, threads, n_envs, n_steps, batch_size, epochs,
          keep_best_every, tensorboard, out_dir, force, as_json, progress):
    """Train PPO from scratch for MODEL on TRACK and write the policy folder OUT."""
    from hexsitl.learning import train as run_training

    if steps is None and minutes is None:
        steps = DEFAULTS.steps
    overrides = {k: v for k, v in dict(n_envs=n_envs, n_steps=n_steps, batch_size=batch_size,
                                       n_epochs=epochs).items() if v is not None}
    if keep_best_every is not None:
        overrides["keep_best_every"] = keep_best_every
    config = TrainConfig(steps=steps, minutes=minutes, seed=seed, physics=physics, recipe=recipe,
                         threads=threads, tensorboard=tensorboard, **overrides)
    t0 = time.monotonic()
    with output_folder(out_dir, force=force) as tmp, training_progress(progress and not as_json, steps) as cb:
        result = run_training(model, track, config, tmp, progress=cb)
    data = {"out": str(out_dir), "recipe": recipe, "steps": result.steps, "threads": result.threads,
            "seconds": round(result.seconds, 2),
            "wall_seconds": round(time.monotonic() - t0, 2),
            "steps_per_second": round(result.steps / max(result.seconds, 1e-9)),
            "episodes": int(result.episode_rewards.size),
            "final_mean_gates": float(result.episode_gates[-100:].mean()) if result.episode_gates.size else 0.0}
    if result.kept is not None:
        data["kept_steps"], data["kept_gates"] = result.kept["steps"], result.kept["gates"]
    emit(data, as_json, lambda d: click.echo(
        f"trained {d['steps']:,} steps ({d['recipe']} recipe) in {d['wall_seconds']} s ({d['seconds']} s of PPO, "
        f"{d['steps_per_second']:,} steps/s, {d['threads']} torch thread{'s' if d['threads'] > 1 else ''}); "
        f"{d['episodes']} episodes, last mean gates {d['final_mean_gates']:.1f}"
        + (f"; kept the policy of step {d['kept_steps']:,} ({d['kept_gates']} gates)" if "kept_steps" in d else "")
        + f" -> {d['out']}"))
