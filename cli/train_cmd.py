"""`hexsitl train`: learn a body's racing controller with PPO."""

from __future__ import annotations

import click

from hexsitl.cli.progress import emit, training_progress


@click.command()
@click.option("--model", "model", default="hexacopter", show_default=True, help="Airframe name or TOML path.")
@click.option("--track", default="circle", show_default=True, help="Track name or TOML path.")
@click.option("--steps", type=int, default=None, help="Env-step budget (reproducible; rounded up to whole rollouts).")
@click.option("--minutes", type=float, default=None, help="Wall-clock budget (NOT reproducible to the step).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--physics", type=click.Choice(["realistic", "paper"]), default="realistic", show_default=True)
@click.option("--threads", type=int, default=1, show_default=True, help="torch threads.")
@click.option("--n-envs", type=int, default=None, help="Parallel envs (default from TrainConfig).")
@click.option("--n-steps", type=int, default=None, help="Rollout length per env.")
@click.option("--batch-size", type=int, default=None, help="PPO minibatch.")
@click.option("--epochs", type=int, default=None, help="PPO epochs per update.")
@click.option("--keep-best-every", type=click.IntRange(min=1), default=None, metavar="STEPS",
              help="Evaluate the 12 s fitness every STEPS env steps and save the best policy seen "
                   "(default: save the final policy, as the paper).")
@click.option("--tensorboard", type=click.Path(), default=None, help="TensorBoard log folder.")
@click.option("--out", "out_dir", type=click.Path(), required=True, help="Training folder to write.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--progress/--no-progress", default=True, help="Show a progress bar.")
def train(model, track, steps, minutes, seed, physics, threads, n_envs, n_steps, batch_size, epochs,
          keep_best_every, tensorboard, out_dir, as_json, progress):
    """Train PPO from scratch for MODEL on TRACK and write the policy folder OUT."""
    from hexsitl.learning import TrainConfig
    from hexsitl.learning import train as run_training

    if steps is None and minutes is None:
        steps = TrainConfig().steps
    overrides = {k: v for k, v in dict(n_envs=n_envs, n_steps=n_steps, batch_size=batch_size,
                                       n_epochs=epochs).items() if v is not None}
    config = TrainConfig(steps=steps, minutes=minutes, seed=seed, physics=physics, threads=threads,
                         tensorboard=tensorboard, keep_best_every=keep_best_every, **overrides)
    with training_progress(progress and not as_json, steps) as cb:
        result = run_training(model, track, config, out_dir, progress=cb)
    data = {"out": str(result.out_dir), "steps": result.steps, "seconds": round(result.seconds, 2),
            "steps_per_second": round(result.steps / max(result.seconds, 1e-9)),
            "episodes": int(result.episode_rewards.size),
            "final_mean_gates": float(result.episode_gates[-100:].mean()) if result.episode_gates.size else 0.0}
    if result.kept is not None:
        data["kept_steps"], data["kept_gates"] = result.kept["steps"], result.kept["gates"]
    emit(data, as_json, lambda d: click.echo(
        f"trained {d['steps']:,} steps in {d['seconds']} s ({d['steps_per_second']:,} steps/s); "
        f"{d['episodes']} episodes, last mean gates {d['final_mean_gates']:.1f}"
        + (f"; kept the policy of step {d['kept_steps']:,} ({d['kept_gates']} gates)" if "kept_steps" in d else "")
        + f" -> {d['out']}"))
