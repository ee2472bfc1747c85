"""Batched racing-env core in numpy (the readable reference; the compiled core must match it).

One `step` call advances every env: physics, gate logic, reward, termination, observation
and auto-reset, with array operations only (no per-env Python loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexsitl.actions import actions_to_commands
from hexsitl.env.config import CrashReason, EnvConfig
from hexsitl.env.starts import start_states
from hexsitl.errors import ConfigError
from hexsitl.observation import OBS_SIZE, observe

#: a state entry beyond this magnitude counts as diverged (crash reason "nonfinite"): an
#: explicit-Euler body tumbling without bound would otherwise overflow float32 observations
DIVERGED = 1e6


@dataclass
class StepOut:
    """What one batched step returns. Arrays over all N envs, then over the M envs that ended.

    obs (N, 16) observations after auto-reset; reward (N,); terminated (N,); truncated (N,);
    done_idx (M,) env indices that ended; terminal_obs (M, 16) their final observation;
    ep_return, ep_length, ep_gates, ep_laps, ep_lap_time (s, nan without a full lap),
    ep_crash (CrashReason values) (M,) each.
    """

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    done_idx: np.ndarray
    terminal_obs: np.ndarray
    ep_return: np.ndarray
    ep_length: np.ndarray
    ep_gates: np.ndarray
    ep_laps: np.ndarray
    ep_lap_time: np.ndarray
    ep_crash: np.ndarray


def body_hover_starts(airframes, config: EnvConfig):
    """(hover quaternion (N, 4), hover rotor speeds (N, n)) per body for realistic starts."""
    from hexsitl.models.hover import hover

    solved = {}  # one hover solve per distinct body (a batch often repeats one airframe)
    for af in airframes:
        if id(af) in solved:
            continue
        res = hover(af)
        if res.feasible:
            solved[id(af)] = (np.asarray(res.attitude, float),
                              af.propeller.omega_max * np.sqrt(np.clip(res.u, 0, 1)))
        else:
            solved[id(af)] = (np.array([1.0, 0, 0, 0]), np.zeros(af.n_rotors))
    return (np.array([solved[id(af)][0] for af in airframes]),
            np.array([solved[id(af)][1] for af in airframes]))


def batch_bodies(airframes, n_envs: int, config: EnvConfig, threads: int, simulator=None):
    """(airframes list of N, Simulator) for a core: one airframe repeated or N of them."""
    from hexsitl.simulator import Simulator

    if not isinstance(airframes, (list, tuple)):
        airframes = [airframes] * n_envs
    if len(airframes) != n_envs:
        raise ConfigError(f"got {len(airframes)} airframes for {n_envs} envs")
    airframes = list(airframes)
    return airframes, simulator or Simulator(airframes, config.physics, threads=threads)


class NumpyRaceCore:
    """N racing envs over a Simulator. Args: airframes (one or N), track, config, n_envs, seed."""

    def __init__(self, airframes, track, config: EnvConfig = EnvConfig(), n_envs: int = 1,
                 seed: int = 0, threads: int = 1, simulator=None):
        self.config, self.track, self.n_envs = config, track, n_envs
        self.airframes, self.sim = batch_bodies(airframes, n_envs, config, threads, simulator)
        self.nx, self.n_act = self.sim.nx, self.sim.nu
        self.obs_size = OBS_SIZE
        self.dt = config.physics.dt
        self.hover_quat, self.hover_omega = body_hover_starts(self.airframes, config)
        self._gates = track.gate_positions
        self._yaws = track.gate_yaws
        self._normals = track.gate_normals
        self._half = track.gate_sizes / 2
        self._lo, self._hi = config.bounds(track)
        self.seed = int(seed)
        self.reset(seed)

    # ---- state ---------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset every env (episode counters restart at 0); returns observations (N, 16)."""
        if seed is not None:
            self.seed = int(seed)
        n = self.n_envs
        self.episode = np.zeros(n, dtype=np.int64)
        self.states = np.zeros((n, self.nx))
        self.target = np.zeros(n, dtype=np.int64)
        self.t = np.zeros(n, dtype=np.int64)
        self.gates = np.zeros(n, dtype=np.int64)
        self.ep_return = np.zeros(n)
        self.lap_start = np.zeros(n, dtype=np.int64)
        self.laps = np.zeros(n, dtype=np.int64)
        self.lap_time_sum = np.zeros(n)
        self.d_prev = np.zeros(n)
        self._start(np.arange(n))
        return self.observe()

    def _start(self, idx: np.ndarray):
        x, target = start_states(self.config, self.track, idx, self.episode[idx], self.seed,
                                 self.hover_quat[idx], self.hover_omega[idx], self.nx)
        self.states[idx] = x
        self.target[idx] = target
        for arr in (self.t, self.gates, self.ep_return, self.lap_start, self.laps, self.lap_time_sum):
            arr[idx] = 0
        self.d_prev[idx] = np.linalg.norm(x[:, 0:3] - self._gates[target], axis=1)

    def observe(self, idx=None) -> np.ndarray:
        idx = np.arange(self.n_envs) if idx is None else idx
        with np.errstate(invalid="ignore", over="ignore"):  # a diverged state observes as zeros
            obs = observe(self.states[idx], self.config.physics.physics, self._gates, self._yaws,
                          self.target[idx], self.track.loop)
        return np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)

    # ---- step ----------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepOut:
        """Advance all envs one control step with actions (N, n) in [-1, 1]."""
        cfg = self.config
        commands = actions_to_commands(np.asarray(actions, dtype=float))
        prev_pos = self.states[:, 0:3].copy()
        self.states = self.sim.step(self.states, commands)
        self.t += 1
        pos = self.states[:, 0:3]
        tgt = self.target
        g, nrm, half = self._gates[tgt], self._normals[tgt], self._half[tgt]
        rel = pos - g
        d = np.linalg.norm(rel, axis=1)
        rates = self.states[:, 9:12] if cfg.physics.physics.value == "paper" else self.states[:, 10:13]
        reward = self.d_prev - d - cfg.rate_penalty * np.linalg.norm(rates, axis=1)

        s_prev = np.einsum("ij,ij->i", prev_pos - g, nrm)
        s_new = np.einsum("ij,ij->i", rel, nrm)
        passed = (s_prev < 0) & (s_new > 0) & np.all(np.abs(rel) < half[:, None], axis=1)
        n_gates = self._gates.shape[0]
        self.gates += passed
        lap_done = passed & ((self.gates % n_gates) == 0)
        self.lap_time_sum += np.where(lap_done, (self.t - self.lap_start) * self.dt, 0.0)
        self.laps += lap_done
        self.lap_start = np.where(lap_done, self.t, self.lap_start)
        finished = passed & (not self.track.loop) & (tgt == n_gates - 1)
        self.target = np.where(passed & ~finished, (tgt + 1) % n_gates, tgt)

        with np.errstate(invalid="ignore"):
            finite = np.all(np.abs(self.states) < DIVERGED, axis=1) & ~self.sim.invalid
        oob = np.any(pos < self._lo, axis=1) | np.any(pos > self._hi, axis=1)
        crash = ~finite | (oob & finite)
        reward = np.where(crash, cfg.crash_reward, reward)
        reward = np.where(np.isfinite(reward), reward, cfg.crash_reward)
        terminated = crash | finished
        truncated = (self.t >= cfg.episode_steps) & ~terminated
        self.ep_return += reward
        self.d_prev = np.linalg.norm(pos - self._gates[self.target], axis=1)

        reason = np.full(self.n_envs, CrashReason.NONE, dtype=np.int64)
        reason = np.where(truncated, CrashReason.TIMEOUT, reason)
        reason = np.where(finished, CrashReason.FINISHED, reason)
        reason = np.where(oob & finite, CrashReason.OUT_OF_BOUNDS, reason)
        reason = np.where(~finite, CrashReason.NONFINITE, reason)
        done = terminated | truncated
        idx = np.flatnonzero(done)
        terminal_obs = self.observe(idx)
        laps = self.laps[idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            lap_time = np.where(laps > 0, self.lap_time_sum[idx] / np.maximum(laps, 1), np.nan)
        ended = (self.ep_return[idx].copy(), self.t[idx].copy(), self.gates[idx].copy(),
                 laps.copy(), lap_time, reason[idx])  # taken before the auto-reset below
        if idx.size:
            self.episode[idx] += 1
            self._start(idx)
        return StepOut(self.observe(), reward, terminated, truncated, idx, terminal_obs, *ended)
