"""A learned policy's fitness flight beside its body's time-optimal flight: what limits the policy, measured.

    nice python benchmarks/learned_vs_optimal_flight.py --policy RUN_OR_ONNX [--policy ...] [--track T]
        [--noise-seeds 8] [--json FILE] [--png FILE]

Nothing is trained. For each policy (a training folder or an exported .onnx; its body, track and
physics are the defaults) it flies the paper's fitness flight (12 s from rest at the track start,
the mean action, `hexsitl.learning.evaluate`) and, for the same body, track and physics, the
time-optimal flight (`hexsitl.optimal.solve_optimal`, default settings) flown closed loop in the
racing env by its tracker (`hexsitl.optimal.tracker`: the optimum's steady lap repeated, 12 s, the
env counting the gates). Both flights are measured the same way (`flight_measures`): gates, lap
times, path length per lap, speed, kinematic acceleration, tilt, body rates, motor-command
saturation, the crossing's margin to the gate opening's edge, height use, the distance to the
out-of-bounds box and the paper's reward (its progress and rate-penalty terms apart, and the
return discounted with the training's gamma).

Then the probes (the candidate explanations):
- `probe`: the policy's mean action in the optimal flight's own states (its observations), against
  the optimal commands (collective command, per-rotor error, saturation of the raw network output);
- `noise`: the tracker (re-synchronised to the nearest reference sample, `tracker_controller`)
  flown with the policy's training noise (Gaussian on the action, std exp(log_std), clipped to
  [-1, 1] as SB3 clips before the env) and the policy itself flown stochastically,
  `--noise-seeds` seeds each (SB3 folders only: an .onnx has no log_std); with `--margins`, each
  line of the sweep too (`--sweep-noise` scales);
- `margins`: the optimum re-solved with the crossings further inside the gates (the fastest
  line at each margin, from the edges towards the centres), each flown by its tracker;
- `aliasing`: whether the optimal commands are a function of the 16 observations (nearest
  neighbour in normalised observation space on the optimal flight's steady laps, at least 5 steps
  apart in time, against the commands' own spread).

`--json` writes a small summary (no trajectories) for docs/lab/data/; `--png` a top view of both
flights coloured by speed, with their height and speed over time.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl.actions import ACTION_RANGE, actions_to_commands, commands_to_actions
from hexsitl.env.config import CrashReason
from hexsitl.env.factory import make_core, resolve_inputs
from hexsitl.learning import artifacts as art
from hexsitl.learning.config import TrainConfig
from hexsitl.learning.evaluate import evaluation_config, load_policy
from hexsitl.models.dynamics import Physics, PhysicsConfig
from hexsitl.observation import observe
from hexsitl.optimal import OptimalConfig, solve_optimal
from hexsitl.optimal.result import tilt
from hexsitl.optimal.step import to_command
from hexsitl.optimal.tracker import gains
from hexsitl.policy.onnx import OnnxPolicy

#: a command this close to 0 or 1 counts as saturated (the mapping's clip gives exactly 0 or 1)
SAT_EPS = 1e-6


@dataclass
class EnvFlight:
    """One episode in the racing env, step by step: T steps.

    states (T + 1, nx) (the start, then after every step); commands (T, n) U applied; actions_raw
    (T, n) the controller's output before any clip (None when unknown); rewards (T,); progress
    (T,) the reward's progress term d_prev - d (0 on a crash step); penalty (T,) its rate penalty;
    passes (P,) step index (0-based, into commands)
    of each gate passed; targets (T,) target gate before each step; end: the end reason.
    """

    states: np.ndarray
    commands: np.ndarray
    actions_raw: np.ndarray | None
    rewards: np.ndarray
    progress: np.ndarray
    penalty: np.ndarray
    passes: np.ndarray
    targets: np.ndarray
    end: str


def fly_env(controller, airframe, track, physics: PhysicsConfig) -> EnvFlight:
    """Fly `controller(k, state (nx,), obs (16,)) -> (action (n,) as the env takes it, raw action or None)`
    for one fitness-flight episode (the track's start, its own bounds, 12 s) in the numpy env core."""
    env = evaluation_config(physics)
    core = make_core(airframe, track, env, n_envs=1, seed=0, backend="numpy")
    obs = core.reset(0)
    states, cmds, raws, rew, prog, pen, passes, targets = [core.states[0].copy()], [], [], [], [], [], [], []
    end = "running"
    for k in range(env.episode_steps):
        a, raw = controller(k, core.states[0].copy(), obs[0])
        a = np.clip(np.asarray(a, float), *ACTION_RANGE)
        d_prev = float(core.d_prev[0])
        gates_before = int(core.gates[0])
        targets.append(int(core.target[0]))
        out = core.step(a[None])
        cmds.append(actions_to_commands(a))
        raws.append(raw)
        rew.append(float(out.reward[0]))
        g = core.track.gate_positions[targets[-1]]
        if out.done_idx.size:  # the core has reset itself: the state after the step is the terminal observation's
            gates_after = int(out.ep_gates[0])
            end = CrashReason(int(out.ep_crash[0])).name.lower()
            term = out.terminal_obs[0]
            states.append(np.full_like(states[0], np.nan))
            pen.append(env.rate_penalty * float(np.linalg.norm(term[9:12])))
            # the progress term towards the gate targeted before the step; |obs[0:3]| is the distance to the
            # target after the step (the same gate unless this step passed it)
            prog.append(rew[-1] + pen[-1] if end == "timeout" else 0.0)
        else:
            gates_after = int(core.gates[0])
            states.append(core.states[0].copy())
            rates = states[-1][9:12] if physics.physics is Physics.PAPER else states[-1][10:13]
            pen.append(env.rate_penalty * float(np.linalg.norm(rates)))
            prog.append(d_prev - float(np.linalg.norm(states[-1][0:3] - g)))
        if gates_after > gates_before:
            passes.append(k)
        if out.done_idx.size:
            break
        obs = out.obs
    raw_arr = None if any(r is None for r in raws) else np.array(raws)
    return EnvFlight(np.array(states), np.array(cmds), raw_arr, np.array(rew), np.array(prog), np.array(pen),
                     np.array(passes, dtype=np.int64), np.array(targets, dtype=np.int64), end)


def flight_measures(f: EnvFlight, track, physics: PhysicsConfig, gamma: float) -> dict:
    """The comparison's measures of one env flight (all SI units; angles in degrees)."""
    dt = physics.dt
    X = f.states[:-1]
    X = X[np.all(np.isfinite(X), axis=1)]
    T = len(f.commands)
    pos, vel = X[:, 0:3], X[:, 3:6]
    speed = np.linalg.norm(vel, axis=1)
    acc = np.linalg.norm(np.diff(vel, axis=0), axis=1) / dt
    paper = physics.physics is Physics.PAPER
    rates = X[:, 9:12] if paper else X[:, 10:13]
    omega = np.linalg.norm(rates, axis=1)
    til = np.degrees(tilt(physics.physics, X))
    U = f.commands
    lo_sat, hi_sat = U <= SAT_EPS, U >= 1 - SAT_EPS
    G = track.n_gates
    # laps: the step after which gates % G == 0
    lap_ends = [int(f.passes[i]) + 1 for i in range(len(f.passes)) if (i + 1) % G == 0]
    bounds = [0] + lap_ends
    lap_times = [round((b - a) * dt, 3) for a, b in zip(bounds[:-1], bounds[1:])]
    seg = np.linalg.norm(np.diff(f.states[:, 0:3], axis=0), axis=1)
    seg = np.where(np.isfinite(seg), seg, 0.0)
    lap_paths = [round(float(seg[a:b].sum()), 3) for a, b in zip(bounds[:-1], bounds[1:])]
    # the gate crossings: how far inside the opening (the env's per-axis test) the crossing point is
    half = track.gate_sizes / 2
    margins, offsets = [], []
    for i, k in enumerate(f.passes):
        gi = i % G
        p = f.states[k + 1, 0:3]
        if not np.all(np.isfinite(p)):  # passed on the episode's last step: the state after it is not kept
            continue
        rel = p - track.gate_positions[gi]
        n = track.gate_normals[gi]
        inplane = rel - np.dot(rel, n) * n
        margins.append(float(half[gi] - np.max(np.abs(inplane))))
        offsets.append(float(np.linalg.norm(inplane)))
    lo, hi = evaluation_config(physics).bounds(track)
    box = float(np.min(np.minimum(pos - lo, hi - pos))) if len(pos) else float("nan")
    disc = gamma ** np.arange(len(f.rewards))
    crashed = f.end not in ("timeout", "running")
    crash_term = float(f.rewards[-1]) if crashed else 0.0
    body = slice(0, len(f.rewards) - 1)  # every step but the last: progress and penalty from the states alone
    check = float(np.max(np.abs(f.progress[body] - f.penalty[body] - f.rewards[body]))) if len(f.rewards) > 1 else 0.0
    steady = lap_times[1:] if len(lap_times) > 1 else lap_times
    steady_paths = lap_paths[1:] if len(lap_paths) > 1 else lap_paths
    return {
        "gates": int(len(f.passes)), "end": f.end, "seconds": round(T * dt, 2),
        "laps": len(lap_times), "lap_times": lap_times, "lap_paths": lap_paths,
        "steady_lap_time": round(float(np.median(steady)), 3) if steady else None,
        "steady_lap_path": round(float(np.median(steady_paths)), 3) if steady_paths else None,
        "speed_mean": round(float(speed.mean()), 2), "speed_p95": round(float(np.percentile(speed, 95)), 2),
        "speed_peak": round(float(speed.max()), 2),
        "acc_mean": round(float(acc.mean()), 1), "acc_p95": round(float(np.percentile(acc, 95)), 1),
        "acc_peak": round(float(acc.max()), 1),
        "tilt_median_deg": round(float(np.median(til)), 1), "tilt_p95_deg": round(float(np.percentile(til, 95)), 1),
        "tilt_peak_deg": round(float(til.max()), 1),
        "rate_median": round(float(np.median(omega)), 2), "rate_p95": round(float(np.percentile(omega, 95)), 2),
        "rate_peak": round(float(omega.max()), 2),
        "collective_mean": round(float(U.mean()), 3),
        "sat_any0": round(float(lo_sat.any(axis=1).mean()), 3), "sat_any1": round(float(hi_sat.any(axis=1).mean()), 3),
        "sat_all1": round(float(hi_sat.all(axis=1).mean()), 3), "sat_all0": round(float(lo_sat.all(axis=1).mean()), 3),
        "sat_rotor_share": round(float((lo_sat | hi_sat).mean()), 3),
        "gate_margin_median": round(float(np.median(margins)), 3) if margins else None,
        "gate_margin_min": round(float(np.min(margins)), 3) if margins else None,
        "gate_offset_median": round(float(np.median(offsets)), 3) if offsets else None,
        "z_min": round(float(pos[:, 2].min()), 2), "z_max": round(float(pos[:, 2].max()), 2),
        "z_std": round(float(pos[:, 2].std()), 3),
        "box_margin_min": round(box, 3),
        "return": round(float(f.rewards.sum()), 2), "return_discounted": round(float((disc * f.rewards).sum()), 2),
        "progress_sum": round(float(f.progress.sum()), 2),
        "rate_penalty_sum": round(float(f.penalty[: len(f.rewards) - int(crashed)].sum()), 2),
        "crash_term": round(crash_term, 2),
        "reward_terms_max_error": check,
        "gate_discount_sum": round(float((gamma ** f.passes).sum()), 3),
        "progress_per_gate": round(float(f.progress.sum() / max(len(f.passes), 1)), 3),
        "progress_per_s": round(float(f.progress.sum() / (T * dt)), 2),
    }


def opening_distance(p: np.ndarray, gate: np.ndarray, normal: np.ndarray, half: float, inset: float) -> float:
    """Distance (m) from p (3,) to the nearest point of a gate's opening shrunk by `inset` (the env's per-axis box)."""
    rel = p - gate
    inplane = rel - np.dot(rel, normal) * normal
    h = max(half - inset, 0.0)
    return float(np.linalg.norm(rel - np.clip(inplane, -h, h)))


def other_rewards(f: EnvFlight, track, gamma: float, bonuses=(1.0, 3.0), inset: float = 0.1) -> dict:
    """Returns of the same flight under other rewards (a measurement, not the env's): the paper's reward
    plus a gate bonus, and "progress in gates": each step's progress towards the target gate's opening
    (shrunk by `inset`) as a share of that segment's distance at its start, so that an episode's sum
    is the gates passed plus the share of the segment flown (crash terms left out)."""
    disc = gamma ** np.arange(len(f.rewards))
    gd = float((gamma ** f.passes).sum())
    out = {}
    for b in bonuses:
        out[f"paper+bonus{b:g}"] = round(float(f.rewards.sum() + b * len(f.passes)), 2)
        out[f"paper+bonus{b:g}_discounted"] = round(float((disc * f.rewards).sum() + b * gd), 2)
    r = np.zeros(len(f.rewards))
    d0 = None
    for k in range(len(f.rewards)):
        if not np.all(np.isfinite(f.states[k + 1])):
            break
        t = f.targets[k]
        g, n, h = track.gate_positions[t], track.gate_normals[t], track.gate_sizes[t] / 2
        before = opening_distance(f.states[k, 0:3], g, n, h, inset)
        if d0 is None:
            d0 = max(before, 1e-3)
        passed = k in set(f.passes.tolist())
        after = 0.0 if passed else opening_distance(f.states[k + 1, 0:3], g, n, h, inset)
        r[k] = (before - after) / d0
        if passed:
            d0 = None
    out["gate_progress"] = round(float(r.sum()), 2)
    out["gate_progress_discounted"] = round(float((disc * r).sum()), 2)
    return out


class Policy:
    """A loaded policy: mean commands, raw mean actions (SB3) and its action noise (SB3)."""

    def __init__(self, path: Path):
        self.path = path
        self.inner = load_policy(path)
        self.onnx = isinstance(self.inner, OnnxPolicy)
        self.log_std = None if self.onnx else self.inner.model.policy.log_std.detach().numpy().astype(float)
        self.gamma = 0.999 if self.onnx else float(self.inner.model.gamma)

    def raw_actions(self, obs: np.ndarray) -> np.ndarray | None:
        """(N, n) the network's mean action before SB3's clip (None for an .onnx)."""
        if self.onnx:
            return None
        import torch  # lazy: the "train" extra

        x = self.inner.norm.apply(np.atleast_2d(obs))
        with torch.no_grad():
            return self.inner.model.policy._predict(torch.as_tensor(np.asarray(x, np.float32)),
                                                    deterministic=True).numpy().astype(float)

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """(N, n) the deterministic action the fitness flight flies (in [-1, 1])."""
        return commands_to_actions(self.inner(np.atleast_2d(obs)))

    def body_track_physics(self, track_override):
        if self.onnx:
            return self.inner.airframe, track_override or self.inner.track, self.inner.physics_config
        cfg = TrainConfig.load(self.path / art.CONFIG)
        af, tr = resolve_inputs(str(self.path / art.AIRFRAME), track_override or str(self.path / art.TRACK))
        return af, tr, PhysicsConfig(cfg.physics) if isinstance(cfg.physics, str) else cfg.physics


def training_episodes(run_dir: Path, last_steps: float = 1e6) -> dict | None:
    """The training's own (noisy) episodes over its last `last_steps` env steps, from its episodes.csv."""
    path = run_dir / art.EPISODES
    if not path.is_file():
        return None
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    end = max(float(r["step"]) for r in rows)
    rows = [r for r in rows if float(r["step"]) > end - last_steps]
    length = np.array([float(r["length"]) for r in rows])
    gates = np.array([float(r["gates"]) for r in rows])
    laps = np.array([float(r["lap_time"]) for r in rows if r["lap_time"]])
    oob = sum(r["crash"] == "out_of_bounds" for r in rows)
    return {"episodes": len(rows), "steps_from": int(end - last_steps),
            "out_of_bounds_share": round(oob / len(rows), 3),
            "gates_per_12s": round(float(gates.sum() / length.sum() * 1200), 1),
            "mean_length_steps": round(float(length.mean()), 1),
            "lap_time_median": round(float(np.median(laps)), 3) if laps.size else None}


def policy_controller(pol: Policy, rng=None):
    def ctl(k, state, obs):
        raw = pol.raw_actions(obs[None])
        a = pol.actions(obs[None])[0]
        if rng is not None:
            a = raw[0] + np.exp(pol.log_std) * rng.standard_normal(a.shape)  # SB3 samples, then clips
        return a, None if raw is None else raw[0]
    return ctl


def tracker_controller(x_ref, v_ref, K, physics: PhysicsConfig, noise_std=None, rng=None, resync: bool = False):
    """The optimum's tracker (v = v_ref_k - K_k (x - x_ref_k), clipped) as a controller, with Gaussian action noise
    of std `noise_std` (n,) when given. resync: the reference sample k is not the clock's but the nearest one
    (position, plus 0.05 s times velocity) among the 3 before to 8 after the last one used, so that noise
    that delays or advances the body does not pull it back to the clock (the noise probes use it)."""
    paper = physics.physics is Physics.PAPER
    last = {"k": -1}

    def ctl(k, state, obs):
        if resync:
            lo, hi = max(last["k"] - 2, 0), min(last["k"] + 9, len(v_ref) - 1)
            d = (np.linalg.norm(x_ref[lo:hi + 1, 0:3] - state[0:3], axis=1)
                 + 0.05 * np.linalg.norm(x_ref[lo:hi + 1, 3:6] - state[3:6], axis=1))
            k = lo + int(np.argmin(d))
            last["k"] = k
        err = state - x_ref[k]
        if paper:
            err[6:9] = (err[6:9] + np.pi) % (2 * np.pi) - np.pi
        v = np.clip(v_ref[k] - K[k] @ err, 0.0, 1.0)
        a = commands_to_actions(to_command(physics.physics, v))
        if noise_std is not None:
            a = a + noise_std * rng.standard_normal(a.shape)
        return a, None
    return ctl


def probe(pol: Policy, opt: EnvFlight, track, physics: PhysicsConfig) -> dict:
    """The policy's mean action in the optimal flight's states against the optimal commands."""
    X = opt.states[:-1][: len(opt.commands)]
    obs = observe(X, physics.physics, track.gate_positions, track.gate_yaws, opt.targets, track.loop)
    U_pol = pol.inner(obs)
    U_opt = opt.commands
    out = {
        "collective_policy": round(float(U_pol.mean()), 3), "collective_optimal": round(float(U_opt.mean()), 3),
        "rmse_per_rotor": round(float(np.sqrt(((U_pol - U_opt) ** 2).mean())), 3),
        "corr_per_rotor": round(float(np.mean([np.corrcoef(U_pol[:, i], U_opt[:, i])[0, 1]
                                                for i in range(U_opt.shape[1])])), 3),
        "corr_collective": round(float(np.corrcoef(U_pol.mean(axis=1), U_opt.mean(axis=1))[0, 1]), 3),
        "sat_rotor_share_policy": round(float(((U_pol <= SAT_EPS) | (U_pol >= 1 - SAT_EPS)).mean()), 3),
        "sat_rotor_share_optimal": round(float(((U_opt <= SAT_EPS) | (U_opt >= 1 - SAT_EPS)).mean()), 3),
    }
    raw = pol.raw_actions(obs)
    if raw is not None:
        out["raw_outside_share"] = round(float((np.abs(raw) > 1).mean()), 3)
        out["raw_abs_p95"] = round(float(np.percentile(np.abs(raw), 95)), 2)
    # the differential part (rotor minus the mean of the rotors): attitude control, not thrust
    dp, do = U_pol - U_pol.mean(axis=1, keepdims=True), U_opt - U_opt.mean(axis=1, keepdims=True)
    out["differential_rms_policy"] = round(float(np.sqrt((dp ** 2).mean())), 3)
    out["differential_rms_optimal"] = round(float(np.sqrt((do ** 2).mean())), 3)
    out["corr_differential"] = round(float(np.corrcoef(dp.ravel(), do.ravel())[0, 1]), 3)
    return out


def aliasing(opt: EnvFlight, track, physics: PhysicsConfig, norm=None, skip: int = 5) -> dict:
    """Nearest-neighbour test of whether the optimal commands are a function of the observation.

    Over the optimal flight's laps 2-4 (the steady lap, which repeats itself exactly, three times):
    for each step its nearest step in observation space (normalised by `norm` (mean, std) or the
    flight's own spread) that is not the same moment of the lap (at least `skip` steps from it and
    from its repeats one lap period away): another part of the lap that looks the same to the
    policy. Reported: that observation distance against the distance between consecutive steps,
    and the command difference there against the commands' median pair distance. Commands that
    differ where observations coincide would be aliasing (the observation could not tell them apart).
    """
    X = opt.states[:-1][: len(opt.commands)]
    obs = observe(X, physics.physics, track.gate_positions, track.gate_yaws, opt.targets, track.loop)
    G = track.n_gates
    if len(opt.passes) < 4 * G:
        raise ValueError("the optimal flight has fewer than four laps")
    start, stop = int(opt.passes[G - 1]) + 1, int(opt.passes[4 * G - 1]) + 1
    period = int(opt.passes[2 * G - 1]) - int(opt.passes[G - 1])
    O, U = obs[start:stop], opt.commands[start:stop]
    mean, std = norm if norm is not None else (O.mean(axis=0), O.std(axis=0) + 1e-6)
    Z = (O - mean) / std
    idx = np.arange(len(Z))
    d_obs, d_cmd = [], []
    for i in range(len(Z)):
        phase = np.abs(idx - i) % period
        other = np.minimum(phase, period - phase) >= skip
        dd = np.linalg.norm(Z[other] - Z[i], axis=1)
        j = idx[other][np.argmin(dd)]
        d_obs.append(float(dd.min()))
        d_cmd.append(float(np.linalg.norm(U[j] - U[i])))
    d_obs, d_cmd = np.array(d_obs), np.array(d_cmd)
    step = np.linalg.norm(np.diff(Z, axis=0), axis=1)
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, len(U), 2000), rng.integers(0, len(U), 2000)
    spread = float(np.median(np.linalg.norm(U[a] - U[b], axis=1)))
    close = d_obs <= np.median(step)
    return {"period_steps": period, "nn_obs_dist_median": round(float(np.median(d_obs)), 3),
            "consecutive_step_obs_dist_median": round(float(np.median(step)), 3),
            "nn_cmd_diff_median": round(float(np.median(d_cmd)), 3),
            "nn_closer_than_one_step": int(close.sum()),
            "nn_cmd_diff_where_closer": round(float(np.median(d_cmd[close])), 3) if close.any() else None,
            "cmd_pair_spread_median": round(spread, 3)}


def expected_clipped(mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """E[clip(mu + sigma e, -1, 1)] for e ~ N(0, 1): the mean action the env gets from SB3's noisy, clipped sample."""
    from scipy.special import ndtr  # lazy: scipy comes with the optimal extra's stack

    a, b = (-1 - mu) / sigma, (1 - mu) / sigma
    pdf = lambda z: np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)  # noqa: E731
    inside = mu * (ndtr(b) - ndtr(a)) + sigma * (pdf(a) - pdf(b))
    return -ndtr(a) + (1 - ndtr(b)) + inside


def noise_compression(pol: Policy, f: EnvFlight) -> dict:
    """The flown mean command against the mean command the same network gives in training (noise, clip)."""
    raw = f.actions_raw
    sigma = np.exp(pol.log_std)[None, :]
    U_flown = actions_to_commands(np.clip(raw, *ACTION_RANGE))
    U_train = actions_to_commands(expected_clipped(raw, sigma))
    def diff_rms(U):  # the rotors' spread about their mean: the attitude-control part of the command
        return round(float(np.sqrt(((U - U.mean(1, keepdims=True)) ** 2).mean())), 3)

    return {"collective_flown": round(float(U_flown.mean()), 3),
            "collective_trained_expectation": round(float(U_train.mean()), 3),
            "rms_difference": round(float(np.sqrt(((U_flown - U_train) ** 2).mean())), 3),
            "differential_rms_flown": diff_rms(U_flown), "differential_rms_trained_expectation": diff_rms(U_train)}


def break_even_bonus(opt: dict, pol: dict) -> dict:
    """The gate bonus (reward per gate, added to the paper's) above which the optimum's flight earns more
    than the policy's (None when the optimum passes no more gates)."""
    def b(r_opt, r_pol, g_opt, g_pol):
        return None if g_opt <= g_pol else round((r_pol - r_opt) / (g_opt - g_pol), 3)
    return {"undiscounted": b(opt["return"], pol["return"], opt["gates"], pol["gates"]),
            "discounted": b(opt["return_discounted"], pol["return_discounted"], opt["gate_discount_sum"],
                            pol["gate_discount_sum"])}


def _runs(res) -> dict:
    return {"gates": [r[0] for r in res], "ends": [r[1] for r in res], "seconds": [r[2] for r in res]}


def noise_runs(pol: Policy, x_ref, v_ref, K, airframe, track, physics, seeds: int, scales) -> dict:
    """Gates and ends of the tracker under the policy's action noise (scaled) and of the stochastic policy."""
    out = {"policy_std": [round(float(s), 3) for s in np.exp(pol.log_std)]}
    for s in scales:
        res = []
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            f = fly_env(tracker_controller(x_ref, v_ref, K, physics, s * np.exp(pol.log_std), rng, resync=True),
                        airframe, track, physics)
            res.append((len(f.passes), f.end, round(len(f.commands) * physics.dt, 2)))
        out[f"tracker_x{s:g}"] = _runs(res)
    res = []
    for seed in range(seeds):
        f = fly_env(policy_controller(pol, np.random.default_rng(seed)), airframe, track, physics)
        res.append((len(f.passes), f.end, round(len(f.commands) * physics.dt, 2)))
    out["policy_stochastic"] = _runs(res)
    return out


def margin_sweep(airframe, track, physics: PhysicsConfig, margins, gamma: float, noise_std=None,
                 seeds: int = 0, noise_scales=()) -> list[dict]:
    """The optimum solved with each gate margin (the crossing that far inside the opening), flown by its tracker:
    the family of fastest lines from the gates' edges towards their centres, each with its gates and paper reward;
    with `noise_std` (n,) also flown `seeds` times by the re-synchronised tracker with that Gaussian action noise
    times each of `noise_scales` (median gates, out-of-bounds ends)."""
    rows = []
    for m in margins:
        c0 = time.process_time()
        res = solve_optimal(airframe, track, physics, OptimalConfig(gate_margin=float(m)))
        cpu = time.process_time() - c0
        row = {"gate_margin": float(m), "converged": bool(res.converged), "fitness": res.fitness,
               "solve_cpu_s": round(cpu, 1)}
        if res.converged:
            x_ref, v_ref, K = gains(res, airframe, physics)
            f = fly_env(tracker_controller(x_ref, v_ref, K, physics), airframe, track, physics)
            fm = flight_measures(f, track, physics, gamma)
            row.update({k: fm[k] for k in ("gates", "end", "steady_lap_time", "steady_lap_path", "speed_mean",
                                           "acc_mean", "tilt_median_deg", "gate_offset_median", "return",
                                           "return_discounted", "progress_per_gate", "rate_penalty_sum")})
            for scale in (noise_scales if noise_std is not None and seeds > 0 else ()):
                runs = [fly_env(tracker_controller(x_ref, v_ref, K, physics, scale * noise_std,
                                                   np.random.default_rng(k), resync=True),
                                airframe, track, physics) for k in range(seeds)]
                row[f"noisy_x{scale:g}_gates_median"] = float(np.median([len(r.passes) for r in runs]))
                row[f"noisy_x{scale:g}_out_of_bounds"] = sum(r.end == "out_of_bounds" for r in runs)
        rows.append(row)
    return rows


def plot(path: Path, flights: dict, track, dt: float) -> None:
    import matplotlib  # lazy: plotting only

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(4.2 * max(len(flights), 2), 8), layout="constrained")
    top, bottom = fig.subfigures(2, 1)
    n = len(flights)
    vmax = max(float(np.nanmax(np.linalg.norm(f.states[:, 3:6], axis=1))) for f in flights.values())
    axes = top.subplots(1, n, squeeze=False)[0]
    sc = None
    for ax, (name, f) in zip(axes, flights.items()):
        P = f.states[np.all(np.isfinite(f.states), axis=1)]
        sc = ax.scatter(P[:, 1], P[:, 0], c=np.linalg.norm(P[:, 3:6], axis=1), s=2, cmap="viridis", vmin=0, vmax=vmax)
        for g, yaw, size in zip(track.gate_positions, track.gate_yaws, track.gate_sizes):
            # the gate's opening seen from above: a segment across the normal
            e = np.array([-math.sin(yaw), math.cos(yaw)]) * size / 2
            ax.plot([g[1] - e[1], g[1] + e[1]], [g[0] - e[0], g[0] + e[0]], "r-", lw=3)
        ax.set_title(f"{name}: {len(f.passes)} gates", fontsize=8)
        ax.set_xlabel("east y (m)")
        ax.set_ylabel("north x (m)")
        ax.set_aspect("equal")
    top.colorbar(sc, ax=list(axes), label="speed (m/s)")
    ax1, ax2 = bottom.subplots(1, 2)
    for name, f in flights.items():
        t = np.arange(len(f.states)) * dt
        ax1.plot(t, -f.states[:, 2], lw=0.8, label=name)
        ax2.plot(t, np.linalg.norm(f.states[:, 3:6], axis=1), lw=0.8, label=name)
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("height -z (m)")
    ax1.legend(fontsize=8)
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("speed (m/s)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


ROWS = [("gates in 12 s", "gates"), ("end", "end"), ("lap times (s)", "lap_times"),
        ("steady lap (s, median after lap 1)", "steady_lap_time"),
        ("path per lap (m, median after lap 1)", "steady_lap_path"),
        ("speed mean / p95 / peak (m/s)", ("speed_mean", "speed_p95", "speed_peak")),
        ("acceleration mean / p95 / peak (m/s^2)", ("acc_mean", "acc_p95", "acc_peak")),
        ("tilt median / p95 / peak (deg)", ("tilt_median_deg", "tilt_p95_deg", "tilt_peak_deg")),
        ("body rate |Omega| median / p95 / peak (rad/s)", ("rate_median", "rate_p95", "rate_peak")),
        ("mean command U", "collective_mean"),
        ("time with any rotor at 0 / any at 1 / all at 1", ("sat_any0", "sat_any1", "sat_all1")),
        ("rotor-steps saturated (share)", "sat_rotor_share"),
        ("raw network output outside [-1, 1] (share)", "raw_outside_share"),
        ("gate crossing: margin to edge median / min (m)", ("gate_margin_median", "gate_margin_min")),
        ("gate crossing: offset from centre median (m)", "gate_offset_median"),
        ("height z min / max (m, NED) / std", ("z_min", "z_max", "z_std")),
        ("closest to the bounds box (m)", "box_margin_min"),
        ("return (paper reward) / discounted", ("return", "return_discounted")),
        ("progress term sum / rate-penalty sum", ("progress_sum", "rate_penalty_sum")),
        ("progress per gate (m) / per second (m/s)", ("progress_per_gate", "progress_per_s"))]


def table(columns: dict) -> str:
    names = list(columns)
    lines = ["| measure | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for label, key in ROWS:
        cells = []
        for n in names:
            m = columns[n]
            if not isinstance(key, tuple) and key not in m:
                cells.append("")
            elif isinstance(key, tuple):
                cells.append(" / ".join(str(m[k]) for k in key))
            elif isinstance(m[key], list):
                v = m[key]
                cells.append(", ".join(f"{x:.2f}" for x in v[:4]) + (f", ... ({len(v)})" if len(v) > 4 else ""))
            else:
                cells.append(str(m[key]))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", action="append", default=[], type=Path,
                    help="training folder or .onnx (repeatable; the first one's body, track and physics are used)")
    ap.add_argument("--track", default=None, help="track (default: the policy's)")
    ap.add_argument("--body", default=None,
                    help="without --policy: the body (name or TOML) whose optimum alone is measured")
    ap.add_argument("--physics", default="paper", help="without --policy: paper | realistic")
    ap.add_argument("--noise-seeds", type=int, default=8)
    ap.add_argument("--noise-scales", default="0.25,0.5,1", help="tracker noise as multiples of the policy's std")
    ap.add_argument("--margins", default="",
                    help="also solve the optimum with these gate margins (m, comma-separated) and fly each")
    ap.add_argument("--sweep-noise", default="0.25,0.5",
                    help="the margin sweep's lines are also flown with these multiples of the first SB3 policy's noise")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--png", type=Path, default=None)
    args = ap.parse_args()

    pols = [Policy(p) for p in args.policy]
    if pols:
        airframe, track, physics = pols[0].body_track_physics(args.track)
    elif args.body and args.track:
        airframe, track = resolve_inputs(args.body, args.track)
        physics = PhysicsConfig(args.physics)
    else:
        raise SystemExit("give --policy, or --body and --track")
    c0 = time.process_time()
    res = solve_optimal(airframe, track, physics)
    solve_cpu = time.process_time() - c0
    if not res.converged:
        raise SystemExit(f"optimum not converged: {res.reason}")
    x_ref, v_ref, K = gains(res, airframe, physics)
    opt = fly_env(tracker_controller(x_ref, v_ref, K, physics), airframe, track, physics)
    gamma = pols[0].gamma if pols else 0.999
    columns = {"optimum (tracker)": flight_measures(opt, track, physics, gamma)}
    rewards = {"optimum (tracker)": other_rewards(opt, track, gamma)}
    flights = {"optimum (tracker)": opt}
    report: dict = {"body": airframe.name, "track": track.name, "physics": physics.physics.value,
                    "optimum": {"fitness": res.fitness, "lap_times": [round(x, 3) for x in res.lap_times],
                                "solve_cpu_s": round(solve_cpu, 2),
                                "peak_tilt_deg": round(math.degrees(res.peak_tilt), 1),
                                "peak_speed": round(res.peak_speed, 2)},
                    "policies": {}}
    for pol in pols:
        name = pol.path.name
        f = fly_env(policy_controller(pol), airframe, track, physics)
        m = flight_measures(f, track, physics, pol.gamma)
        if f.actions_raw is not None:
            m["raw_outside_share"] = round(float((np.abs(f.actions_raw) > 1).mean()), 3)
        columns[name] = m
        flights[name] = f
        rewards[name] = other_rewards(f, track, pol.gamma)
        entry = {"flight": m, "probe": probe(pol, opt, track, physics),
                 "break_even_gate_bonus": break_even_bonus(columns["optimum (tracker)"], m)}
        if f.actions_raw is not None:
            entry["noise_compression"] = noise_compression(pol, f)
        if pol.log_std is not None and args.noise_seeds > 0:
            scales = [float(s) for s in args.noise_scales.split(",")]
            entry["noise"] = noise_runs(pol, x_ref, v_ref, K, airframe, track, physics, args.noise_seeds, scales)
        if not pol.onnx:
            entry["training_episodes"] = training_episodes(pol.path)
            nm = pol.inner.norm
            entry["aliasing_policy_norm"] = aliasing(opt, track, physics, (nm.mean, np.sqrt(nm.var + nm.eps)))
        report["policies"][name] = entry
    report["optimum_flight"] = columns["optimum (tracker)"]
    report["other_rewards"] = rewards
    report["aliasing"] = aliasing(opt, track, physics)

    print(f"{airframe.name}, {track.name}, {physics.physics.value}: optimal fitness {res.fitness} "
          f"(laps {', '.join(f'{x:.2f}' for x in res.lap_times)} s; solve {solve_cpu:.1f} CPU-s)\n")
    print(table(columns))
    print("\nthe same flights' returns under other rewards (measured, not trained):")
    keys = list(next(iter(rewards.values())))
    print("| reward | " + " | ".join(rewards) + " |\n" + "|---" * (len(rewards) + 1) + "|")
    for k in keys:
        print(f"| {k} | " + " | ".join(str(r[k]) for r in rewards.values()) + " |")
    for name, e in report["policies"].items():
        print(f"\n{name}: probe (the policy in the optimal flight's states): {json.dumps(e['probe'])}")
        print(f"{name}: gate bonus above which the optimum's flight out-earns it: "
              f"{json.dumps(e['break_even_gate_bonus'])}")
        if "noise_compression" in e:
            print(f"{name}: its commands flown (mean) vs expected in training (noise, clip): "
                  f"{json.dumps(e['noise_compression'])}")
        if e.get("training_episodes"):
            print(f"{name}: its training episodes (noisy, training starts and box): "
                  f"{json.dumps(e['training_episodes'])}")
        if "noise" in e:
            print(f"{name}: noise: {json.dumps(e['noise'])}")
        if "aliasing_policy_norm" in e:
            print(f"{name}: aliasing in the policy's normalisation: {json.dumps(e['aliasing_policy_norm'])}")
    print(f"\naliasing (optimal commands vs observations, the flight's own spread): {json.dumps(report['aliasing'])}")
    if args.margins:
        margins = [float(m) for m in args.margins.split(",")]
        noisy = next((p for p in pols if p.log_std is not None), None)
        std = None if noisy is None else np.exp(noisy.log_std)
        sweep_scales = [float(x) for x in args.sweep_noise.split(",")]
        report["margin_sweep"] = margin_sweep(airframe, track, physics, margins, gamma, std, args.noise_seeds,
                                              sweep_scales)
        report["margin_sweep_noise_std"] = None if std is None else [round(float(x), 3) for x in std]
        cols = ["gate_margin", "fitness", "gates", "steady_lap_time", "steady_lap_path", "speed_mean", "acc_mean",
                "gate_offset_median", "return", "return_discounted", "progress_per_gate", "rate_penalty_sum"]
        if std is not None:
            cols += [f"noisy_x{x:g}_{k}" for x in sweep_scales for k in ("gates_median", "out_of_bounds")]
        print("\nthe optimum with the crossings further inside the gates (each flown by its tracker):")
        print("| " + " | ".join(cols) + " |\n" + "|---" * len(cols) + "|")
        for row in report["margin_sweep"]:
            print("| " + " | ".join(str(row.get(c, "")) for c in cols) + " |")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
        print(f"wrote {args.json}")
    if args.png:
        plot(args.png, flights, track, physics.dt)
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
