"""Smoke test of hexsitl.demo: the WHOLE `hexsitl demo` chain at a tiny budget, its outputs checked by value.

One run (module fixture) of every step: hexacopter, model-based flight, a real evolution (1 + 1
bodies, one generation, one PPO rollout of 32 envs x 64 steps per training, one fresh seed),
the final training, the best body's time-optimal flight, the 3-D replay of its evaluation flight
with that flight beside it, the ONNX / PX4 / FMU exports, the SITL flight over MAVLink from the
ground station (3 simulated s of mission) and the optimal pilot's race over MAVLink. It prints
through the CLI's printer, so the command's output is checked from the same run. About half a
minute on 2 busy cores; nothing here depends on how long it took. The tiny policies fly no gates
in the evaluation flight; the SITL vehicle flies the legs of a policy that fails its preflight
model-based, so its gates are whatever that flight reports, and the test checks they agree
everywhere they are written.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import sys
import zipfile
from pathlib import Path

import click
import numpy as np
import pytest

from hexsitl.cli.demo_cmd import _Printer
from hexsitl.demo import (
    REPLAY_FILE,
    SETPOINTS,
    DemoConfig,
    DemoObserver,
    DemoResult,
    Step,
    race_replay,
    run_demo,
)
from hexsitl.errors import ConfigError, OutputError

MISSING = [name for name in ("pymavlink", "onnxruntime", "onnx", "torch", "stable_baselines3")
           if importlib.util.find_spec(name) is None]
pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(bool(MISSING), reason=f"the demo needs {', '.join(MISSING)} (extras: learning, export, sitl)"),
    pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                       reason="the demo's FMU export compiles with gcc"),
]

TINY_PPO = {"n_envs": 32, "n_steps": 64, "batch_size": 512, "n_epochs": 1}
TINY = DemoConfig(mu=1, lambda_=1, generations=1, steps=2048, inherit_steps=2048, fresh_seeds=1,
                  train_options=TINY_PPO, workers=1, final_steps=2048, sitl_mission_s=12.0,
                  sitl_log="sitl-flight.jsonl")


class Recorder(_Printer):
    """The CLI's printer, also recording the order of the hooks it heard."""

    def __init__(self, config, shown):
        super().__init__(config, shown)
        self.heard: list[tuple[str, Step]] = []
        self.progress = 0

    def step_started(self, step, plan):
        self.heard.append(("start", step))
        super().step_started(step, plan)

    def step_done(self, step, result):
        self.heard.append(("done", step))
        super().step_done(step, result)

    def evolution_progress(self, progress):
        self.progress += 1
        super().evolution_progress(progress)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    recorder = Recorder(TINY, out)
    with pytest.MonkeyPatch.context() as mp:  # the printer writes with click.echo: capture it here
        lines: list[str] = []
        mp.setattr(click, "echo", lambda message="", **kw: lines.append(str(message)))
        mp.setattr(click, "secho", lambda message="", **kw: lines.append(str(message)))
        result = run_demo(TINY, out, observer=recorder)
    return result, out, recorder, "\n".join(lines)


def test_every_step_ran_in_order(demo):
    result, out, recorder, _ = demo
    assert isinstance(result, DemoResult) and result.config == TINY
    assert recorder.heard == [(kind, step) for step in Step for kind in ("start", "done")]
    assert recorder.progress > 0  # the evolution reported its progress


def test_outputs_exist_and_load(demo):
    result, out, _, _ = demo
    from hexsitl.exporters.px4 import read_params_file
    from hexsitl.learning import evaluate
    from hexsitl.models.airframe import Airframe
    from hexsitl.policy.onnx import read_metadata

    for png in (result.hexacopter.drawing, result.best.drawing, result.final.flight_drawing):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the exported body is the evolution's best, and the ONNX policy says so in its metadata
    selected = Airframe.load(out / result.best.selected / "airframe.toml", allow_collisions=True)
    assert np.array_equal(selected.genome, result.best.airframe.genome)
    assert result.best.mass == pytest.approx(selected.mass)
    meta = read_metadata(out / result.exports.onnx)
    assert np.array_equal(meta.airframe.genome, selected.genome) and meta.n_rotors == len(selected.genome)
    assert meta.airframe.mass == pytest.approx(selected.mass)
    assert meta.track.name == TINY.track and meta.physics.physics.value == TINY.evolution_config().physics
    assert meta.training["steps"] == TINY.final_steps
    # the ONNX controller flies what the final training's evaluation flew
    assert evaluate(out / result.exports.onnx).gates == result.exports.onnx_gates == result.final.gates
    assert evaluate(out / result.final.policy_dir).gates == result.final.gates
    params = read_params_file(out / result.exports.px4)
    assert params["CA_ROTOR_COUNT"][0] == len(selected.genome)
    with zipfile.ZipFile(out / result.exports.fmu) as fmu:
        assert "modelDescription.xml" in fmu.namelist()
    assert json.loads((out / result.final.policy_dir / "evolution.json").read_text()) == json.loads(
        (out / result.best.selected / "evolution.json").read_text())


def test_typed_results_are_sane(demo):
    result, out, _, _ = demo
    h = result.hexacopter
    assert h.hover_feasible and len(h.hover_u) == 6 and all(0 < u < 1 for u in h.hover_u)
    assert h.thrust_to_weight > 1 and h.mass > 0 and all(i > 0 for i in h.inertia_diag)
    mf = result.model_flight
    assert mf.setpoints == SETPOINTS and mf.seconds_each == TINY.setpoint_seconds and mf.final_error < 0.05
    ev = result.evolution
    assert (out / ev.run_dir).is_dir() and [g.generation for g in ev.generations] == [0, 1]
    assert ev.trainings == 5  # 1 initial + 1 offspring + 1 baseline + 2 fresh (best and baseline, one seed)
    assert len(ev.fresh_seeds) == 1 and len(ev.fresh_best) == len(ev.fresh_baseline) == 1
    assert ev.best_fitness == max(g.best_fitness for g in ev.generations)
    assert result.final.steps == TINY.final_steps and result.final.threads == TINY.final_threads
    assert result.final.crashed == (result.final.crash is not None)
    assert (result.exports.px4 is not None) == result.best.hover_feasible


@pytest.mark.skipif(importlib.util.find_spec("viser") is None, reason="the replay needs viser (the view extra)")
def test_the_replay_carries_the_best_bodys_race(demo):
    """The replay in the output folder, decoded, is the final training's evaluation flight of the best body."""
    from hexsitl.learning import evaluate
    from hexsitl.view.evaluation import flight_of
    from hexsitl.view.flight import resample
    from hexsitl.view.replay import BODY, read_replay

    result, out, _, text = demo
    r = result.replay
    assert r.skipped is None and r.path == Path(REPLAY_FILE) and r.optimal == result.optimum.converged
    ev = evaluate(out / result.final.policy_dir)  # deterministic: the flight the demo replayed
    assert ev.gates == result.final.gates
    f = flight_of(ev).flight
    frames = resample(f, r.fps)
    rec = read_replay(out / r.path)
    assert r.frames == len(frames) and r.duration == pytest.approx(f.duration)
    assert rec["durationSeconds"] == pytest.approx(f.duration, abs=1e-9)
    np.testing.assert_allclose(sorted({t for t, _ in rec["messages"]}), f.times[frames], atol=1e-9)
    moves = [m["position"] for _, m in rec["messages"] if m["type"] == "SetPositionMessage" and m["name"] == BODY]
    np.testing.assert_allclose(moves[-1], f.positions[-1])  # where the race ended
    names = {m.get("name") for _, m in rec["messages"]}
    n = result.best.airframe.n_rotors  # the best body's rotors, no more
    assert {f"{BODY}/rotor{i}" for i in range(n)} <= names and f"{BODY}/rotor{n}" not in names
    assert {f"/track/gate{i}" for i in range(4)} <= names and "/trail" in names
    assert ("/optimal/path" in names) == r.optimal  # the time-optimal flight drawn beside the race
    title = next(m for _, m in rec["messages"] if m.get("name") == "/hud")["props"]["text"]
    assert title.startswith(f"best body: {result.final.gates:.0f} gate")
    beside = " and its time-optimal trajectory" if r.optimal else ""
    assert f"3-D replay of the race{beside} -> {out / r.path} ({r.frames} frames over {r.duration:.2f} s" in text


def test_the_replay_is_skipped_with_a_note_without_viser(tmp_path, monkeypatch):
    from hexsitl.learning import evaluate

    ev = evaluate(Path(__file__).parent / "fixtures" / "sitl_policy.onnx")
    monkeypatch.setitem(sys.modules, "viser", None)  # as if the view extra were not installed
    r = race_replay(ev, tmp_path)
    assert r.path is None and r.frames == 0 and "pip install 'hexsitl[view]'" in r.skipped
    assert list(tmp_path.iterdir()) == []
    lines: list[str] = []
    monkeypatch.setattr(click, "secho", lambda message="", **kw: lines.append(str(message)))
    _Printer(TINY, tmp_path).step_done(Step.REPLAY, r)
    assert lines == [f"no 3-D replay of the race: {r.skipped}"]


def test_sitl_flight_agrees_with_its_log(demo):
    result, _, _, _ = demo
    s = result.sitl
    assert s is not None and s.exit_code == 0 and "handler errors 0" in s.sitl_summary
    assert s.track == TINY.track and s.landed and s.disarmed and s.takeoff_altitude == pytest.approx(2.0, abs=0.2)
    n_gates = _track_gates()  # the mission loops over the track's gates
    assert s.gates_reached == len(s.gate_seqs)
    reached = [e for e in s.events if e.startswith("gate reached: item ")]
    assert [int(e.split()[3]) for e in reached] == list(s.gate_seqs)
    mission = TINY.sitl_mission_s + TINY.sitl_approach_s  # the approach to the track start, then the race
    over = [e for e in s.events if e.startswith(f"mission time of {mission:g} s over: ")]
    assert len(over) == 1 and over[0].endswith(f" of {TINY.sitl_gate_cap} gates")
    counted = int(over[0].split("over: ")[1].split()[0])  # the vehicle's own count (its STATUSTEXT)
    # the seqs heard are the mission's items in order from item 0; a datagram the ground station lost
    # (UDP beside a busy test run) shows as a seq skipping ahead, and the vehicle's count includes it
    assert _implied(s.gate_seqs, n_gates, first=0) == counted
    assert counted - s.gates_reached <= max(1, counted // 10)


def test_the_policys_race_is_counted_from_its_take_over(demo):
    result, _, _, text = demo
    s, race = result.sitl, result.sitl_race
    assert race is not None and race.seconds == TINY.sitl_mission_s
    assert race.mission_start == s.text_time("pilot ") is not None
    assert race.mission_gates == s.gates_within(race.mission_start, TINY.sitl_mission_s)
    takeover = s.text_time("policy: takes over at gate ")
    assert race.start == takeover
    model_flies = any("model flies" in e for e in s.events)  # the preflight failed: no policy leg
    assert (takeover is None) == model_flies
    if takeover is None:  # the tiny policy may fail its preflight: then the model flies and nothing is timed
        assert race.gates is None and "no take-over heard; MISSION_ITEM_REACHED: - gates" in text
    else:
        assert race.mission_start <= race.start <= race.mission_start + TINY.sitl_approach_s  # the race fits
        assert not race.cut_short and race.gates <= s.gates_reached
        assert f"{race.gates} gates in {TINY.sitl_mission_s:g} s from its take-over" in text



def test_the_optimum_is_the_best_bodys_and_above_its_policy(demo):
    from hexsitl.optimal import OptimalConfig, solve_optimal
    from hexsitl.tracks import Track

    result, _, _, text = demo
    o = result.optimum
    assert o is not None and o.converged and o.status == "Solve_Succeeded" and o.physics == "paper"
    again = solve_optimal(result.best.airframe, Track.load(TINY.track), o.physics, OptimalConfig())  # deterministic
    assert o.fitness == again.fitness and o.lap_times == pytest.approx(again.lap_times)
    assert len(o.gate_times) == o.fitness  # the SITL's gate tracker on the optimal flight agrees with the solver
    assert list(o.gate_times) == sorted(o.gate_times) and 0 < o.gate_times[0] and o.gate_times[-1] <= 12.0
    assert o.policy_gates == result.final.gates <= o.fitness  # no policy above its optimum
    assert o.ratio == pytest.approx(result.final.gates / o.fitness)
    assert f"optimal fitness {o.fitness} gates in 12 s" in text


def _track_gates() -> int:
    from hexsitl.tracks import Track

    return len(Track.load(TINY.track).gates)


def _implied(seqs, n_gates: int, first: int | None = None) -> int:
    """Gates passed according to MISSION_ITEM_REACHED seqs heard in order on a looping mission of
    n_gates items: a seq that skips ahead counts the gates whose messages were lost, a repeated seq
    counts once; `first`: the item the flight began at (None: the first seq heard)."""
    if not seqs:
        return 0
    start = seqs[0] if first is None else first
    return 1 + (seqs[0] - start) % n_gates + sum((b - a) % n_gates for a, b in zip(seqs, seqs[1:]))


def _flown(flight, start: float, seconds: float) -> int:
    """Gates the vehicle passed in (start, start + seconds], from the MISSION_ITEM_REACHED seqs heard
    there, those the ground station lost included (`_implied`)."""
    return _implied([q for q, t in zip(flight.gate_seqs, flight.gate_times) if start < t <= start + seconds],
                    _track_gates())


def test_counting_gates_from_the_seqs_heard():
    assert _implied([], 4) == 0 and _implied([2], 4) == 1 and _implied([2], 4, first=0) == 3
    assert _implied([0, 1, 2, 3, 0, 1], 4, first=0) == 6
    assert _implied([0, 1, 3, 0], 4, first=0) == 5  # item 2's message lost
    assert _implied([0, 1, 1, 2], 4, first=0) == 3  # a repeated message is one gate, not a lap


def test_optimal_pilot_races_over_mavlink(demo):
    result, _, _, text = demo
    r, o = result.optimal_sitl, result.optimum
    assert r is not None and r.skipped is None, r
    f = r.flight
    assert f.exit_code == 0 and "handler errors 0" in f.sitl_summary and f.landed and f.disarmed
    assert any(t.startswith("vehicle: pilot optimal: all legs optimal") for t in f.events)
    assert r.race_start == f.text_time("optimal: race start") and r.race_start is not None and not r.cut_short
    assert r.seconds == TINY.sitl_mission_s and r.optimum == o.gates_within(TINY.sitl_mission_s)
    assert r.gates == f.gates_within(r.race_start, TINY.sitl_mission_s)
    assert _flown(f, r.race_start, TINY.sitl_mission_s) >= 0.9 * r.optimum
    # the trajectory starts where the takeoff left it: the race starts with the Mission command
    assert r.mission_start == f.text_time("pilot optimal: ") and 0 <= r.race_start - r.mission_start <= 0.02 + 1e-9
    assert r.mission_gates == f.gates_within(r.mission_start, TINY.sitl_mission_s)
    assert _flown(f, r.mission_start, TINY.sitl_mission_s) >= 0.9 * r.optimum
    assert f.gate_seqs[:4] == (0, 1, 2, 3) and r.policy_gates == result.sitl_race.gates
    assert (f"gates by MISSION_ITEM_REACHED: optimal pilot {r.gates} gates in {r.seconds:g} s from its race start, "
            f"{r.mission_gates} gates from the Mission command; learned policy ") in text
    assert f"the optimum {r.optimum} gates in {r.seconds:g} s" in text


def test_sitl_flight_agrees_with_the_vehicles_flight_log(demo):
    """The vehicle's own record (its JSON-lines flight log) of the gates the ground station counted."""
    result, out, _, _ = demo
    assert result.sitl_log == Path(TINY.sitl_log)
    records = [json.loads(line) for line in (out / result.sitl_log).read_text().splitlines()]
    passed = [re.fullmatch(r"gate \d+ \(item (\d+)\) passed", r.get("event", "")) for r in records]
    assert [int(m.group(1)) for m in passed if m] == list(result.sitl.gate_seqs)
    assert any(r.get("event") == "param HX_MIS_LOOP = 1" for r in records)  # the ground station's race setting
    samples = [r for r in records if "pos" in r]
    assert samples and samples[-1]["armed"] is False and abs(samples[-1]["pos"][2]) < 0.1  # landed, disarmed
    # the vehicle disarmed before the ground station's last reading of its clock (after that the
    # vehicle process runs on until it is stopped, longer on a loaded machine)
    assert max(r["t"] for r in samples if r["armed"]) <= result.sitl.sim_seconds


def test_cli_printer_output(demo):
    result, out, _, text = demo
    assert f"ONNX controller -> {out / 'best.onnx'}" in text and f"FMU -> {out / 'best.fmu'}" in text
    assert f"(the 12 s evaluation flight: {result.final.gates}), " \
           f"{result.sitl_race.mission_gates} gates from the Mission command; landed True, disarmed True" in text
    assert f"training its controller on for {TINY.final_steps / 1e6:g} M steps" in text
    assert text.count("generation ") >= 2 and "heartbeat {'type': 13, 'autopilot': 12, 'sysid': 1, 'compid': 1}" in text


def test_defaults_are_the_demo_budget():
    c = DemoConfig()
    evo = c.evolution_config()
    assert (evo.mu, evo.lambda_, evo.generations, evo.steps, evo.inherit_steps) == (2, 2, 2, 6_000_000, 2_000_000)
    assert evo.inherit and evo.init == "around:hexacopter" and evo.init_mutations == 1 and evo.fresh_seeds == 1
    assert evo.train_options_dict == {"keep_best_every": 1_000_000, "random_gate": 0.75}  # the lab preset's
    final = c.final_train_config(evo)
    assert (final.steps, final.threads, final.keep_best_every, final.random_gate) == (3_000_000, 1, 500_000, 0.75)
    assert (c.sitl_mission_s, c.sitl_gate_cap) == (12.0, 10_000)
    assert (c.optimal, c.optimal_approach_s) == (True, 6.0)


@pytest.mark.parametrize("changes", [dict(final_steps=0), dict(final_threads=0), dict(sitl_mission_s=0.0),
                                     dict(sitl_timeout_s=float("nan")), dict(workers=-1), dict(mu=0),
                                     dict(final_keep_best_every=0), dict(train_options={"steps": 5}),
                                     dict(sitl_log="../outside.jsonl"), dict(sitl_log=""),
                                     dict(optimal_approach_s=0.0)])
def test_bad_config_is_refused(changes):
    with pytest.raises(ConfigError):
        DemoConfig(**changes)


def test_occupied_folder_refused_before_anything_runs(tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    heard = []

    class Listening(DemoObserver):
        def step_started(self, step, plan):
            heard.append(step)

    with pytest.raises(OutputError):
        run_demo(TINY, tmp_path, observer=Listening())
    assert heard == [] and (tmp_path / "keep.txt").read_text() == "x"
