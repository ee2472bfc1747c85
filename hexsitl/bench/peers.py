"""Peer-simulator throughput probes, run as standalone scripts by hexsitl.bench.throughput.

This file imports nothing from hexsitl: `hexsitl.bench.throughput` runs it as
`python peers.py <peer> --threads T --min-time S --repeats R` with an interpreter that has
the peer installed (the `bench` extra, or a separate environment), one peer per process, with
OMP_NUM_THREADS and SCIPY_ARRAY_API=1 set. Each measurement is printed as one JSON line
{"sim", "variant", "batch", "steps_per_s", "note"}; a missing peer prints nothing and exits 3.
Commands are random, the same for every step; rates are the best of the repeats after a warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def best_rate(step, min_time: float, repeats: int) -> float:
    """Best calls/s of step() over `repeats` runs of at least `min_time` s, after a warm-up."""
    warm_end = time.perf_counter() + min(0.5, 2 * min_time)
    while time.perf_counter() < warm_end:
        step()
    best = 0.0
    for _ in range(repeats):
        calls, start = 0, time.perf_counter()
        while True:
            step()
            calls += 1
            now = time.perf_counter()
            if now - start >= min_time:
                break
        best = max(best, calls / (now - start))
    return best


def emit(sim, variant, batch, rate, note=""):
    print(json.dumps({"sim": sim, "variant": variant, "batch": batch, "steps_per_s": rate, "note": note}),
          flush=True)


def version_of(dist: str) -> str:
    from importlib.metadata import version

    try:
        return version(dist)
    except Exception:  # noqa: BLE001 - a version string is decoration only
        return "?"


# ---- l2f (RLtools C++ via pybind11) --------------------------------------------------------
def bench_l2f(args):
    import l2f
    import numpy as np

    vec = l2f.vector1024
    batch = 1024
    device, rng, env = l2f.Device(), vec.VectorRng(), vec.VectorEnvironment()
    params, state, next_state = vec.VectorParameters(), vec.VectorState(), vec.VectorState()
    vec.initialize_rng(device, rng, 0)
    vec.initialize_environment(device, env)
    vec.sample_initial_parameters(device, env, params, rng)
    vec.sample_initial_state(device, env, params, state, rng)
    action_dim = 4
    actions = np.random.default_rng(0).uniform(-1, 1, (batch, action_dim)).astype(np.float32)
    obs = np.zeros((batch, env.OBSERVATION_DIM), dtype=np.float32)
    rewards = np.zeros(batch, dtype=np.float32)
    terminated = np.zeros(batch, dtype=bool)
    pair = [state, next_state]
    flip = {"k": 0}

    def dynamics():
        a, b = pair[flip["k"]], pair[1 - flip["k"]]
        vec.step(device, env, params, a, actions, b, rng)
        flip["k"] ^= 1

    def env_step():  # what a vector env does per step: dynamics, reward, termination, reset, observation
        vec.step(device, env, params, state, actions, next_state, rng)
        vec.reward(device, env, params, state, actions, next_state, rewards, rng)
        vec.terminated(device, env, params, next_state, terminated, rng)
        state.assign(next_state)
        vec.sample_initial_state_if_truncated(device, env, params, state, terminated, rng)
        vec.observe(device, env, params, state, obs, rng)

    note = f"l2f {version_of('l2f')}, float32, quadrotor"
    emit("l2f", "dynamics step", batch, best_rate(dynamics, args.min_time, args.repeats) * batch, note)
    emit("l2f", "env step", batch, best_rate(env_step, args.min_time, args.repeats) * batch, note)


# ---- crazyflow (JAX) -----------------------------------------------------------------------
def bench_crazyflow(args):
    os.environ.setdefault("SCIPY_ARRAY_API", "1")  # crazyflow refuses to import without it
    import jax
    import numpy as np
    from crazyflow.sim import Sim

    batch = 1024
    note = f"crazyflow {version_of('crazyflow')}, JAX CPU float32, {{}}"
    for integrator in ("euler", "rk4"):
        sim = Sim(n_worlds=batch, n_drones=1, dynamics="first_principles", control="rotor_vel",
                  integrator=integrator, freq=100)
        lo, hi = 10000.0, 20000.0  # RPM, inside the motor limits (the sim clips anyway)
        cmd = jax.numpy.asarray(np.random.default_rng(0).uniform(lo, hi, (batch, 1, 4)), dtype=np.float32)
        sim.reset()

        def step(sim=sim, cmd=cmd):
            sim.rotor_vel_control(cmd)
            sim.step(1)
            jax.block_until_ready(sim.data.states.pos)

        rate = best_rate(step, args.min_time, args.repeats) * batch
        emit("crazyflow", f"sim step ({integrator})", batch, rate,
             note.format("first_principles dynamics, rotor_vel control"))

    import crazyflow  # noqa: F401 - registers the environments
    import gymnasium

    envs = gymnasium.make_vec("DroneReachPos-v0", num_envs=batch, freq=100, device="cpu")
    action = np.zeros((batch, 4), dtype=np.float32)
    envs.reset(seed=0)

    def env_step():
        envs.step(action)
        jax.block_until_ready(envs.unwrapped.sim.data.states.pos)

    rate = best_rate(env_step, args.min_time, args.repeats) * batch
    emit("crazyflow", "env step (DroneReachPos)", batch, rate, note.format("so_rpy dynamics, attitude"))


# ---- RotorPy (torch, batched) --------------------------------------------------------------
def bench_rotorpy(args):
    import numpy as np
    import torch
    from rotorpy.learning.quadrotor_environments import QuadrotorEnv
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams

    torch.set_num_threads(args.threads)
    batch = 512
    device = torch.device("cpu")
    hover = 1788.53  # rad/s, RotorPy's own crazyflie hover speed

    def initial():
        return {"x": torch.zeros(batch, 3, dtype=torch.double), "v": torch.zeros(batch, 3, dtype=torch.double),
                "q": torch.tensor([0.0, 0, 0, 1], dtype=torch.double).repeat(batch, 1),
                "w": torch.zeros(batch, 3, dtype=torch.double), "wind": torch.zeros(batch, 3, dtype=torch.double),
                "rotor_speeds": torch.full((batch, 4), hover, dtype=torch.double)}

    params = BatchedMultirotorParams([dict(quad_params) for _ in range(batch)], batch, device)
    speeds = torch.from_numpy(np.random.default_rng(0).uniform(0.8, 1.2, (batch, 4)) * hover)
    note = f"rotorpy {version_of('rotorpy')}, torch CPU float64, crazyflie"
    vehicle = BatchedMultirotor(params, batch, initial(), device, integrator="rk4")
    state = {"s": initial()}

    def dynamics():
        state["s"] = vehicle.step(state["s"], {"cmd_motor_speeds": speeds}, 0.01)

    emit("rotorpy", "vehicle step (rk4)", batch, best_rate(dynamics, args.min_time, args.repeats) * batch, note)
    env = QuadrotorEnv(batch, initial(), control_mode="cmd_motor_speeds", quad_params=dict(quad_params))
    env.reset()
    action = np.random.default_rng(1).uniform(-1, 1, (batch, 4))

    def env_step():
        env.step(action)

    emit("rotorpy", "env step (QuadrotorEnv)", batch, best_rate(env_step, args.min_time, args.repeats) * batch,
         note + ", rk4")


PEERS = {"l2f": bench_l2f, "crazyflow": bench_crazyflow, "rotorpy": bench_rotorpy}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("peer", choices=sorted(PEERS))
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--min-time", type=float, default=0.5)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):  # every peer gets the same number of cores
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, set(cores[: max(1, args.threads)]))
    try:
        PEERS[args.peer](args)
    except ImportError as exc:
        print(f"{args.peer} is not installed: {exc}", file=sys.stderr)
        sys.exit(3)


if __name__ == "__main__":
    main()
