"""The SITL gate tracker (hexsitl/sitl/gates.py) against the racing env core's gate rule
(hexsitl/env/core.py, NumpyRaceCore.step) on the same trajectories.

Every trajectory is made by the real env core stepping the real simulator: the body is placed
(position and velocity) and stepped, and the tracker is fed every position the core uses. The
two must agree on every step about whether a gate was passed, which one, the next target and
the laps. Cases: a policy flying laps, grazing the frame (just inside, exactly on it, just
outside, in y and z), passing backwards then forwards, stopping on the plane, the wrong gate,
and the end of a track that does not loop.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hexsitl.env.config import CrashReason, EnvConfig, StartConfig
from hexsitl.env.core import NumpyRaceCore
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import PhysicsConfig
from hexsitl.sitl.gates import GateTracker
from hexsitl.tracks import load_track

POLICY = Path(__file__).parent / "fixtures" / "sitl_policy.onnx"
DT = 0.01


def make_core(track, steps: int = 100_000):
    cfg = EnvConfig(physics=PhysicsConfig(physics="realistic", dt=DT), episode_steps=steps,
                    start=StartConfig(enabled=False), bounds_margin=(1.0, 1.0, 1.0))  # room for the frame's top bar
    return NumpyRaceCore(Airframe.load("hexacopter"), track, cfg, n_envs=1)


class Pair:
    """A core and a tracker fed the same positions; `step` checks that they agree."""

    def __init__(self, track):
        self.track = track
        self.core = make_core(track)
        self.hover = self.core.states[0].copy()
        self.tracker = GateTracker(track, target=int(self.core.target[0]))
        self.tracker.resync(self.core.states[0, 0:3])
        self.passes = []  # (core says, tracker says) per step where either passed

    def place(self, position, velocity=(0.0, 0.0, 0.0)) -> None:
        """Put the body at `position` with `velocity` (attitude and rotors at hover)."""
        x = self.hover.copy()
        x[0:3], x[3:6] = position, velocity
        self.core.states[0] = x
        self.core.d_prev[0] = np.linalg.norm(x[0:3] - self.core._gates[self.core.target[0]])
        self.tracker.resync(x[0:3])  # a teleport is not a step: the next one starts here

    def step(self, n: int = 1, action=None) -> None:
        for _ in range(n):
            before_gates, before_target = int(self.core.gates[0]), int(self.core.target[0])
            a = np.zeros((1, self.core.n_act)) if action is None else action(self.core.states[0], before_target)
            out = self.core.step(a)
            assert out.done_idx.size == 0, CrashReason(out.ep_crash[0])  # episodes never end here
            core_passed = int(self.core.gates[0]) - before_gates == 1
            got = self.tracker.update(self.core.states[0, 0:3])
            core_gate = before_target if core_passed else None
            assert got == core_gate, (self.tracker.target, before_target, self.core.states[0, 0:3])
            if core_passed:
                self.passes.append(core_gate)
            assert self.tracker.target == int(self.core.target[0])
            assert self.tracker.laps == int(self.core.laps[0])


def test_policy_laps_agree():
    """A policy flying the circle for 12 s: every pass and lap at the same step."""
    pytest.importorskip("onnxruntime")
    from hexsitl.sitl.policy_pilot import OnnxPilot

    pilot = OnnxPilot(POLICY)
    track = load_track("circle")
    pair = Pair(track)
    start = pilot.contract.track.start_position
    pair.place(start)

    def act(state, target):
        return (2.0 * pilot.act(state, track, target) - 1.0)[None]  # U = (a + 1) / 2

    pair.step(1200, act)
    assert len(pair.passes) >= 5 and pair.tracker.laps >= 1  # the fixture policy is slow, not fast
    assert pair.passes[:5] == [0, 1, 2, 3, 0]


def _gate0(track):
    g = track.gate_positions[0]
    assert track.gate_yaws[0] == 0.0  # normal +x
    return g, track.gate_sizes[0] / 2


@pytest.mark.parametrize("offset, passes", [
    ((0.0, 0.999, 0.0), 1),   # just inside the frame in y
    ((0.0, 1.0, 0.0), 0),     # exactly on the frame: not inside (strict)
    ((0.0, 1.001, 0.0), 0),   # just outside
    ((0.0, -0.999, 0.0), 1),
    ((0.0, 0.0, 0.999), 1),   # grazing the bottom bar (z down)
    ((0.0, 0.0, -1.0), 0),    # on the top bar
    ((0.0, 0.99, -0.99), 1),  # the corner
])
def test_grazing_the_frame(offset, passes):
    track = load_track("circle")
    g, half = _gate0(track)
    assert half == 1.0
    pair = Pair(track)
    pair.place(g + np.array([-0.05, 0.0, 0.0]) + np.array(offset), (2.0, 0.0, 0.0))
    pair.step(6)
    assert len(pair.passes) == passes


def test_backwards_then_forwards_and_stopping_on_the_plane():
    track = load_track("circle")
    g, _ = _gate0(track)
    pair = Pair(track)
    pair.place(g + [0.05, 0.2, 0.0], (-2.0, 0.0, 0.0))  # in front, flying backwards through it
    pair.step(6)
    assert pair.passes == [] and pair.tracker.signed_distance(pair.core.states[0, 0:3]) < 0
    pair.place(g + [-0.05, 0.2, 0.0], (2.0, 0.0, 0.0))  # then forwards
    pair.step(6)
    assert pair.passes == [0] and pair.tracker.target == 1
    # gate 1 (normal +y): placed exactly on its plane, then moving forwards: no pass (from 0, not < 0)
    g1 = track.gate_positions[1]
    pair.place(g1 + [0.0, 0.0, 0.1], (0.0, 2.0, 0.0))
    assert pair.tracker.signed_distance(pair.core.states[0, 0:3]) == 0.0
    pair.step(3)
    assert pair.passes == [0]
    pair.place(g1 + [0.0, -0.05, 0.1], (0.0, 2.0, 0.0))
    pair.step(6)
    assert pair.passes == [0, 1]


def test_the_wrong_gate_does_not_count():
    track = load_track("circle")
    pair = Pair(track)
    g2 = track.gate_positions[2]  # the target is gate 0; fly through gate 2 (normal -x)
    pair.place(g2 + [0.05, 0.0, 0.0], (-2.0, 0.0, 0.0))
    pair.step(6)
    assert pair.passes == [] and pair.tracker.target == 0


def test_teleported_laps_agree():
    """Three laps of forward passes at each gate, at varied points of the frame."""
    track = load_track("circle")
    pair = Pair(track)
    rng = np.random.default_rng(7)
    for k in list(range(track.n_gates)) * 3:
        n = track.gate_normals[k]
        side = np.array([-n[1], n[0], 0.0])
        point = track.gate_positions[k] + side * rng.uniform(-0.9, 0.9) + [0, 0, rng.uniform(-0.9, 0.9)]
        pair.place(point - 0.05 * n, 2.0 * n)
        pair.step(6)
    assert pair.passes == [0, 1, 2, 3] * 3 and pair.tracker.laps == 3 == int(pair.core.laps[0])


def test_open_track_finishes_on_its_last_gate():
    track = dataclasses.replace(load_track("circle"), loop=False)
    pair = Pair(track)
    for k in range(track.n_gates - 1):
        n = track.gate_normals[k]
        pair.place(track.gate_positions[k] - 0.05 * n, 2.0 * n)
        pair.step(6)
    assert pair.passes == [0, 1, 2]
    k = track.n_gates - 1
    n = track.gate_normals[k]
    start = track.gate_positions[k] - 0.05 * n
    pair.place(start, 2.0 * n)
    # step until the core finishes; the tracker gets the position the core passed with
    for _ in range(6):
        prev = pair.core.states[0].copy()
        before = int(pair.core.gates[0])
        out = pair.core.step(np.zeros((1, pair.core.n_act)))
        if out.done_idx.size:
            assert out.ep_crash[0] == CrashReason.FINISHED and int(out.ep_gates[0]) == before + 1
            new = pair.core.sim.step(prev[None], np.full((1, pair.core.n_act), 0.5))[0, 0:3]
            assert pair.tracker.update(new) == k and pair.tracker.done
            break
        assert pair.tracker.update(pair.core.states[0, 0:3]) is None
    else:
        raise AssertionError("the core never finished the open track")


def test_once_tracker_stops_a_looping_track_after_its_last_gate():
    """The vehicle's missions flown once: same passes as the env, then done instead of wrapping."""
    track = load_track("circle")
    once = GateTracker(track, once=True)
    pair = Pair(track)
    once.update(pair.core.states[0, 0:3])
    for k in range(track.n_gates):
        n = track.gate_normals[k]
        pair.place(track.gate_positions[k] - 0.05 * n, 2.0 * n)
        once.resync(pair.core.states[0, 0:3])
        for _ in range(6):
            pair.step(1)
            once.update(pair.core.states[0, 0:3])
    assert pair.passes == [0, 1, 2, 3] and pair.tracker.target == 0
    assert once.done and once.passed == 4 and once.target == track.n_gates
