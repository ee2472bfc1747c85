"""Train a body's racing controller from scratch with SB3 PPO over the batched env."""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.atomic import check_folder_target
from hexsitl.cpu import resolve_threads
from hexsitl.env.config import EnvConfig, StartConfig
from hexsitl.env.extras import Extras, wrap
from hexsitl.learning import artifacts as art
from hexsitl.learning.config import TrainConfig
from hexsitl.models.dynamics import PhysicsConfig


@dataclass(frozen=True)
class TrainResult:
    """What a training produced. episode_rewards/episode_steps: (E,) in finishing order.

    kept: with keep_best_every, the saved checkpoint {"steps", "gates", "return"}; else None.
    """

    out_dir: Path
    steps: int
    seconds: float
    episode_rewards: np.ndarray
    episode_steps: np.ndarray
    episode_gates: np.ndarray
    kept: dict | None = None
    threads: int = 1  # the torch threads it ran with ("auto" resolved)


def env_config_for(config: TrainConfig) -> EnvConfig:
    """The EnvConfig a training config implies."""
    start = StartConfig(enabled=config.start_random, position=config.start_position,
                        velocity=config.start_velocity, attitude=config.start_attitude,
                        rates=config.start_rates, random_gate=float(config.random_gate),
                        gate_offset=float(config.gate_offset))
    return EnvConfig(physics=PhysicsConfig(config.physics), start=start, episode_steps=config.episode_steps,
                     bounds_margin=config.bounds_margin)


def extras_for(config: TrainConfig) -> Extras:
    """The training extras (fitness starts at rest, gate-start speeds, gate bonus) of a config."""
    return Extras(rest_start=float(config.rest_start), gate_speed=config.gate_speed,
                  gate_bonus=float(config.gate_bonus))


class LinearSchedule:
    """Learning rate decaying linearly from `start` to `end` over the budget.

    With a step budget SB3's progress (1 -> 0) drives it; with a wall-clock budget the elapsed
    fraction of `seconds` does (clock started at construction). Plain data, so it pickles.
    """

    def __init__(self, start: float, end: float, seconds: float | None = None):
        self.start, self.end, self.seconds, self.t0 = start, end, seconds, time.time()

    def __call__(self, progress_remaining: float) -> float:
        if self.seconds is not None:
            progress_remaining = max(0.0, 1.0 - (time.time() - self.t0) / self.seconds)
        return self.end + (self.start - self.end) * progress_remaining


def build_ppo(config: TrainConfig, venv):
    """The SB3 PPO object for `config` (policy and value MLPs, ReLU, CPU)."""
    import torch
    from stable_baselines3 import PPO

    arch = list(config.net_arch)
    policy_kwargs = dict(net_arch=dict(pi=arch, vf=arch), activation_fn=torch.nn.ReLU,
                         log_std_init=config.log_std_init)
    lr = config.learning_rate
    if config.final_learning_rate is not None:
        seconds = None if config.steps is not None else 60.0 * config.minutes
        lr = LinearSchedule(config.learning_rate, config.final_learning_rate, seconds)
    return PPO("MlpPolicy", venv, learning_rate=lr, n_steps=config.n_steps,
               batch_size=config.batch_size, n_epochs=config.n_epochs, gamma=config.gamma,
               gae_lambda=config.gae_lambda, clip_range=config.clip_range, ent_coef=config.ent_coef,
               vf_coef=config.vf_coef, max_grad_norm=config.max_grad_norm,
               policy_kwargs=policy_kwargs, seed=config.seed, device="cpu", verbose=0,
               tensorboard_log=config.tensorboard)


def _bias_to_hover(model, airframe) -> None:
    """Set the action layer's bias to the hover command a* = 2 U* - 1 (no-op if infeasible)."""
    import torch

    from hexsitl.models.hover import hover

    res = hover(airframe)
    if res.feasible:
        with torch.no_grad():
            model.policy.action_net.bias.copy_(torch.as_tensor(2.0 * np.asarray(res.u) - 1.0))


def _callback(config: TrainConfig, venv, progress):
    from stable_baselines3.common.callbacks import BaseCallback

    deadline = None if config.minutes is None else time.time() + 60.0 * config.minutes
    total = config.steps

    class Budget(BaseCallback):
        def _on_step(self) -> bool:
            if progress is not None and self.n_calls % 16 == 0:
                eps = venv.episodes[-64:]
                gates = float(np.mean([e["gates"] for e in eps])) if eps else 0.0
                ret = float(np.mean([e["return"] for e in eps])) if eps else float("nan")
                progress(self.num_timesteps, total, gates, ret)
            return deadline is None or time.time() < deadline

    return Budget()


def warm_start(model, venv, source) -> dict:
    """Load a trained policy folder's weights and observation normalisation into `model`/`venv`.

    The policy and value networks (and the Gaussian's log std) take the source's weights; the
    running normalisation takes its mean, variance and count, so it goes on from where the
    source's training left it. The optimiser starts fresh. Observation and action sizes must
    match (same rotor count). Returns {"source": path, "count": normalisation count}.

    Raises:
        TrainingError: the folder is not a policy folder, or its shapes differ.
    """
    import torch
    from stable_baselines3 import PPO

    from hexsitl.errors import TrainingError

    source = art.check_run_dir(source)
    parent = PPO.load(source / art.MODEL, device="cpu")
    theirs, ours = parent.policy.state_dict(), model.policy.state_dict()
    if set(theirs) != set(ours) or any(theirs[k].shape != ours[k].shape for k in ours):
        raise TrainingError(f"{source}: its policy's shapes differ from this body's "
                            f"(observation {parent.observation_space.shape}, action {parent.action_space.shape})")
    with torch.no_grad():
        model.policy.load_state_dict(theirs)
    count = 0.0
    norm_path = source / art.NORMALISATION
    if hasattr(venv, "obs_rms") and norm_path.is_file():
        norm = art.Normalisation.load(norm_path)
        if norm.mean.shape != venv.obs_rms.mean.shape:
            raise TrainingError(f"{source}: normalisation of size {norm.mean.size}, this env observes "
                                f"{venv.obs_rms.mean.size}")
        count = norm.count if norm.count > 0 else 1.0e6
        venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = norm.mean.copy(), norm.var.copy(), count
    return {"source": str(source), "count": float(count)}


def train(airframe, track, config: TrainConfig, out_dir, progress=None, callbacks=(),
          init_from=None, force: bool = False) -> TrainResult:
    """Train PPO for `airframe` on `track` (from scratch, or warm from `init_from`); write `out_dir`.

    Args:
        airframe: Airframe or bundled name/path. track: Track or bundled name/path.
        config: the budget (steps or minutes), seed, threads and PPO settings.
        out_dir: folder to create (or an empty one) with model.zip, normalisation.npz,
            config.toml, airframe.toml, track.toml, episodes.csv, summary.json. A folder that
            holds something is refused with OutputError, as `hexsitl train --out` refuses it.
        progress: optional callable(steps_done, steps_total | None, mean_gates, mean_return).
        callbacks: extra SB3 callbacks (e.g. benchmarks evaluating checkpoints).
        init_from: a trained policy folder to start from (its weights and normalisation, see
            `warm_start`; evolution's inheritance); None trains from scratch.
        force: replace what `out_dir` holds (it is removed before training starts).
    The step budget is rounded up to whole rollouts (n_envs * n_steps). With the same seed,
    thread count, machine and step budget the result is identical; `threads = "auto"` picks the
    count from the cores free at the start (config.toml records the count used).
    """
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    from hexsitl.env.factory import make_core, resolve_inputs
    from hexsitl.env.vec_env import RaceVecEnv

    airframe, track = resolve_inputs(airframe, track)
    if init_from is not None:
        art.check_run_dir(init_from)  # before anything is written
    out_dir = check_folder_target(out_dir, force=force, protect=() if init_from is None else (init_from,))
    if force and out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    threads = resolve_threads(config.threads)
    config = config.replace(threads=threads)  # saved as run: a rerun of config.toml repeats it
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        set_random_seed(config.seed)
        core = wrap(make_core(airframe, track, env_config_for(config), n_envs=config.n_envs,
                              seed=config.seed, backend=config.backend), extras_for(config))
        raw = RaceVecEnv(core)
        venv = VecNormalize(raw, norm_obs=config.normalize_obs, norm_reward=False, clip_obs=10.0,
                            gamma=config.gamma) if config.normalize_obs else raw
        venv.seed(config.seed)
        model = build_ppo(config, venv)
        warm = None
        if init_from is not None:
            warm = warm_start(model, venv, init_from)
        elif config.hover_bias:
            _bias_to_hover(model, airframe)
        budget = config.steps if config.steps is not None else 10**12
        keeper = None
        if config.keep_best_every is not None:
            from hexsitl.learning.checkpoints import BestCheckpoint

            keeper = BestCheckpoint(airframe, track, config.physics, config.keep_best_every,
                                    at_start=init_from is not None)
            callbacks = (*callbacks, keeper.callback())
        t0 = time.time()
        model.learn(total_timesteps=budget, callback=[_callback(config, raw, progress), *callbacks])
        seconds = time.time() - t0
        kept = keeper.restore(model, venv) if keeper is not None else None
    finally:
        torch.set_num_threads(previous_threads)

    model.save(out_dir / art.MODEL)
    if config.normalize_obs:
        norm = art.Normalisation(venv.obs_rms.mean.copy(), venv.obs_rms.var.copy(), venv.clip_obs, venv.epsilon,
                                 float(venv.obs_rms.count))
    else:
        norm = art.Normalisation.identity(core.obs_size)
    norm.save(out_dir / art.NORMALISATION)
    config.save(out_dir / art.CONFIG)
    airframe.save(out_dir / art.AIRFRAME)
    track.save(out_dir / art.TRACK)
    art.write_episodes(out_dir / art.EPISODES, raw.episodes)
    steps = int(model.num_timesteps)
    summary = {"steps": steps, "seconds": seconds, "steps_per_second": steps / max(seconds, 1e-9),
               "episodes": len(raw.episodes), "seed": config.seed, "physics": config.physics,
               "threads": threads, "recipe": config.recipe}
    if keeper is not None:
        summary["checkpoints"], summary["kept"] = keeper.records, kept
    if warm is not None:
        summary["warm_start"] = warm
    (out_dir / art.SUMMARY).write_text(json.dumps(summary, indent=2))
    eps = raw.episodes
    return TrainResult(out_dir, steps, seconds,
                       np.array([e["return"] for e in eps]), np.array([e["step"] for e in eps], dtype=np.int64),
                       np.array([e["gates"] for e in eps], dtype=np.int64), kept, threads)

