"""Fitness of the policy being trained, measured at checkpoints.

`checkpoint_callback` records it every so many training seconds (learning-curve benchmarks);
`BestCheckpoint` keeps the best policy seen, every so many env steps (`keep_best_every`).
"""

from __future__ import annotations

import time

import numpy as np

from hexsitl.actions import ACTION_RANGE, actions_to_commands


class LivePolicy:
    """The deterministic commands of an SB3 model mid-training, with the live normalisation."""

    def __init__(self, model, venv):
        self.model, self.venv = model, venv

    def __call__(self, obs):
        import torch

        x = self.venv.normalize_obs(obs) if hasattr(self.venv, "normalize_obs") else obs
        with torch.no_grad():
            a = self.model.policy._predict(torch.as_tensor(np.asarray(x, np.float32)), deterministic=True).numpy()
        return actions_to_commands(np.clip(a, *ACTION_RANGE))


def live_fitness(model, venv, airframe, track, physics: str) -> tuple[int, float]:
    """(gates, episode return) of the paper's 12 s evaluation of the policy being trained."""
    from hexsitl.learning.evaluate import evaluation_config, rollout

    out, _, _ = rollout(LivePolicy(model, venv), airframe, track, evaluation_config(physics))
    return int(out.ep_gates[0]), float(out.ep_return[0])


def checkpoint_callback(airframe, track, physics: str, every_seconds: float, records: list,
                        stop_after_seconds: float | None = None):
    """An SB3 callback appending (train_seconds, steps, gates) every `every_seconds` of training.

    Evaluation time is excluded from the training clock; training stops after
    `stop_after_seconds` of it (None: the step budget decides).
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoints(BaseCallback):
        def _on_training_start(self):
            self.t0 = time.time()
            self.paused = 0.0
            self.next = every_seconds

        def _record(self, elapsed):
            t = time.time()
            gates, _ = live_fitness(self.model, self.training_env, airframe, track, physics)
            records.append((elapsed, int(self.num_timesteps), gates))
            self.paused += time.time() - t

        def _on_training_end(self):
            self._record(time.time() - self.t0 - self.paused)

        def _on_rollout_end(self):
            elapsed = time.time() - self.t0 - self.paused
            if elapsed >= self.next:
                self._record(elapsed)
                self.next += every_seconds

        def _on_step(self):
            if stop_after_seconds is None or self.n_calls % 8:
                return True
            return time.time() - self.t0 - self.paused < stop_after_seconds

    return Checkpoints()


class BestCheckpoint:
    """Evaluate the policy every `every_steps` env steps (between updates) and keep the best.

    The evaluation is the paper's fitness: the deterministic 12 s rollout from the track's
    start with the track's own bounds. Best = most gates, then the higher episode return.
    The final policy is always evaluated too, and with `at_start` (warm starts) the starting
    policy as well, so a warm start never keeps a policy worse than the one it started from.
    `callback()` is the SB3 callback; after training, `restore(model, venv)` puts the best
    weights and normalisation statistics back. Evaluations use no random numbers, so a
    step-budget training stays reproducible.
    """

    def __init__(self, airframe, track, physics: str, every_steps: int, at_start: bool = False):
        self.airframe, self.track, self.physics, self.every = airframe, track, physics, int(every_steps)
        #: also evaluate before the first update (a warm start: the inherited policy is a candidate)
        self.at_start = bool(at_start)
        #: {"steps", "gates", "return"} of every evaluation, in order
        self.records: list[dict] = []
        #: the record of the kept policy
        self.best: dict | None = None
        self._state = None

    def evaluate(self, model, venv) -> None:
        gates, ret = live_fitness(model, venv, self.airframe, self.track, self.physics)
        rec = {"steps": int(model.num_timesteps), "gates": gates, "return": ret}
        self.records.append(rec)
        if self.best is None or (gates, ret) > (self.best["gates"], self.best["return"]):
            self.best = rec
            rms = getattr(venv, "obs_rms", None)
            self._state = ({k: v.detach().clone() for k, v in model.policy.state_dict().items()},
                           None if rms is None else (rms.mean.copy(), rms.var.copy(), rms.count))

    def callback(self):
        from stable_baselines3.common.callbacks import BaseCallback

        keeper = self

        class KeepBest(BaseCallback):
            def _on_training_start(self):
                self.next = keeper.every
                if keeper.at_start:
                    keeper.evaluate(self.model, self.training_env)

            def _on_rollout_start(self):
                # after the previous rollout's update: the policy that num_timesteps trained
                if self.num_timesteps >= self.next:
                    keeper.evaluate(self.model, self.training_env)
                    while self.next <= self.num_timesteps:
                        self.next += keeper.every

            def _on_training_end(self):
                if not keeper.records or keeper.records[-1]["steps"] != self.num_timesteps:
                    keeper.evaluate(self.model, self.training_env)

            def _on_step(self):
                return True

        return KeepBest()

    def restore(self, model, venv) -> dict | None:
        """Load the best policy (and its normalisation) into model and venv; return its record."""
        if self._state is None:
            return None
        weights, rms = self._state
        model.policy.load_state_dict(weights)
        if rms is not None:
            venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = rms[0].copy(), rms[1].copy(), rms[2]
        return self.best
