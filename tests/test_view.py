"""3-D replay: the HTML file carries the whole flight (decoded), and a headless Chromium draws gates, body and trail."""

from __future__ import annotations

import json
import shutil
import subprocess
import types

import numpy as np
import pytest

pytest.importorskip("viser")

from hexsitl.cli.main import main  # noqa: E402
from hexsitl.models.airframe import Airframe  # noqa: E402
from hexsitl.sitl.flightlog import FlightLog  # noqa: E402
from hexsitl.ulog_flight import trajectory_to_ulog  # noqa: E402
from hexsitl.view.evaluation import evaluation_flight  # noqa: E402
from hexsitl.view.flight import ViewFlight, resample  # noqa: E402
from hexsitl.view.replay import BODY, GHOST, read_replay, write_replay  # noqa: E402
from hexsitl.view.scene import spin_arc, thrust_arrows  # noqa: E402

POLICY = "tests/fixtures/sitl_policy.onnx"


@pytest.fixture(scope="module")
def race():
    """The fixture policy's evaluation flight (circle, 12 s), flown as `hexsitl evaluate` flies it."""
    return evaluation_flight(POLICY)


@pytest.fixture(scope="module")
def replay(race, tmp_path_factory):
    path = tmp_path_factory.mktemp("view") / "race.html"
    f = race.flight
    optimal = (f.times[::10], f.positions[::10] + np.array([0.0, 0.0, -0.3]))
    write_replay(f, race.airframe, race.track, path, optimal=optimal, fps=25.0, title="fixture")
    return path


def _body_updates(rec, kind):
    return [(t, m) for t, m in rec["messages"] if m["type"] == kind and m["name"] == BODY]


def test_replay_carries_the_whole_flight(race, replay):
    f = race.flight
    assert race.result.steps == len(f.times) == 1200  # the whole 12 s evaluation
    rec = read_replay(replay)
    assert rec["durationSeconds"] == pytest.approx(f.duration, abs=1e-9)
    frames = resample(f, 25.0)
    assert len(frames) == int(np.ceil(f.duration * 25)) + 1  # one frame per 1/25 s, the last one included
    times = f.times[frames] - f.times[0]
    # the recording's clock stops at each frame's flight time and nowhere else
    np.testing.assert_allclose(sorted({t for t, _ in rec["messages"]}), times, atol=1e-9)
    # the body's pose at each frame (viser sends a value only when it changes: carry the last one forward)
    for kind, key, value in (("SetPositionMessage", "position", f.positions[frames]),
                             ("SetOrientationMessage", "wxyz", f.quaternions[frames])):
        shown, updates, current = [], iter(_body_updates(rec, kind)), None
        pending = next(updates, None)
        initial = [0.0, 0.0, 0.0] if key == "position" else [1.0, 0.0, 0.0, 0.0]
        for t in times:
            while pending is not None and pending[0] <= t + 1e-12:
                current = pending[1][key]
                pending = next(updates, None)
            shown.append(initial if current is None else current)
        np.testing.assert_allclose(shown, value, atol=1e-12)
    ghost = [m["position"] for _, m in rec["messages"] if m["type"] == "SetPositionMessage" and m["name"] == GHOST]
    assert len(ghost) > len(frames) * 0.9  # moves with the flight time (still once the optimum has ended)
    np.testing.assert_allclose(ghost[-1], f.positions[::10][-1] + [0.0, 0.0, -0.3])
    names = {m.get("name") for _, m in rec["messages"]}
    assert {f"/track/gate{i}" for i in range(race.track.n_gates)} <= names
    assert {"/trail", "/track/bounds", f"{BODY}/arms", f"{BODY}/thrust", "/optimal/path"} <= names
    assert {f"{BODY}/rotor{i}" for i in range(race.airframe.n_rotors)} <= names
    assert "viser" in replay.read_text()[:2000].lower() and "http://" not in _script_srcs(replay)


def _script_srcs(path) -> str:
    """The src= of every script tag: none may load from the network."""
    import re

    return " ".join(re.findall(r'<script[^>]*src="([^"]*)"', path.read_text()))


def test_the_recorded_attitude_is_the_simulated_one(race):
    """The evaluation keeps the states it flew: check the attitude against a rollout of the core of our own."""
    from hexsitl.actions import commands_to_actions
    from hexsitl.env.factory import make_core
    from hexsitl.env.starts import euler_to_quat
    from hexsitl.learning.evaluate import evaluation_config, load_policy
    from hexsitl.observation import kinematics

    policy = load_policy(POLICY)
    config = evaluation_config(policy.physics_config)
    core = make_core(race.airframe, race.track, config, n_envs=1, seed=0)
    obs = core.reset(0)
    euler = []
    for _ in range(len(race.flight.times)):
        euler.append(kinematics(core.states[:1], config.physics.physics)[2][0])
        obs = core.step(commands_to_actions(policy(obs))).obs
    e = np.array(euler)
    assert np.ptp(e[:, 2]) > 3.0  # it flew round the circle
    q = euler_to_quat(e[:, 0], e[:, 1], e[:, 2])
    np.testing.assert_allclose(np.abs(np.sum(q * race.flight.quaternions, axis=1)), 1.0, atol=1e-6)


def test_evaluation_flight_as_a_ulog(race, tmp_path):
    import pyulog
    from pyulog.px4 import PX4ULog

    from hexsitl.view.evaluation import write_evaluation_ulog

    log = pyulog.ULog(str(write_evaluation_ulog(POLICY, tmp_path / "eval.ulg")))
    assert not log.file_corruption
    PX4ULog(log).add_roll_pitch_yaw()
    f = race.flight
    pos = log.get_dataset("vehicle_local_position").data
    np.testing.assert_allclose(np.stack([pos[k] for k in "xyz"], 1), f.positions, atol=1e-5)
    speed = np.linalg.norm(np.stack([pos[k] for k in ("vx", "vy", "vz")], 1), axis=1)
    np.testing.assert_allclose(speed[1:-1], f.speeds[1:-1], rtol=0.05, atol=0.02)  # vs differentiated positions
    att = log.get_dataset("vehicle_attitude").data
    q = np.stack([att[f"q[{i}]"] for i in range(4)], 1)
    np.testing.assert_allclose(np.abs(np.sum(q * f.quaternions, axis=1)), 1.0, atol=1e-6)
    passes = [m.message for m in log.logged_messages]
    assert len(passes) == race.result.gates and passes[0] == "gate 0 passed"
    assert log.get_dataset("hexsitl_pilot").data["gates_passed"][-1] == race.result.gates


def test_body_geometry_from_the_genome():
    body = Airframe.load("tilted")
    r, d = np.asarray(body.motor_positions), np.asarray(body.motor_axes)
    arrows = thrust_arrows(r, d, np.array([0.0, 0.25, 1.0] + [0.49] * (body.n_rotors - 3)))
    np.testing.assert_allclose(arrows[:, 0], r, atol=1e-6)
    lengths = np.linalg.norm(arrows[:, 1] - arrows[:, 0], axis=1)
    np.testing.assert_allclose(lengths[1:3] / lengths[2], [0.5, 1.0], rtol=1e-5)  # sqrt(U)
    np.testing.assert_allclose((arrows[:, 1] - arrows[:, 0]) / lengths[:, None], d, atol=1e-5)
    # the spin arc turns about -spin d, right-handed: its sweep's cross product points along -spin d
    for i in range(body.n_rotors):
        arc = spin_arc(r[i], d[i], 0.05, body.spin[i])
        a, b = arc[0, 0] - r[i], arc[4, 0] - r[i]
        assert np.dot(np.cross(a, b), -body.spin[i] * d[i]) > 0


def test_view_command_replays_ulog_and_jsonl_logs(race, tmp_path, capsys):
    f = race.flight
    states = np.hstack([f.positions, np.zeros((len(f.times), 3)), f.quaternions, np.zeros((len(f.times), 3))])
    ulg = trajectory_to_ulog(tmp_path / "flight.ulg", f.times, states, f.commands, "realistic",
                             airframe=race.airframe, track=race.track)
    out = tmp_path / "from_ulog.html"
    with pytest.raises(SystemExit) as done:  # the log names its body and track: no --track needed
        main(["view", str(ulg), "--out", str(out), "--json"])
    assert done.value.code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["source"] == "ulog" and report["frames"] == len(resample(f, 25.0))
    rec = read_replay(out)
    assert rec["durationSeconds"] == pytest.approx(f.duration, abs=1e-6)
    assert {f"/track/gate{i}" for i in range(race.track.n_gates)} <= {m.get("name") for _, m in rec["messages"]}
    last = _body_updates(rec, "SetPositionMessage")[-1][1]["position"]
    np.testing.assert_allclose(last, f.positions[-1], atol=1e-5)  # float32 in the log

    # the SITL's JSON-lines log, written by its own writer
    log = FlightLog(tmp_path / "sitl.jsonl", sample_period=0.1)
    euler = np.array([[0.1 * np.sin(k), 0.0, 0.05 * k] for k in range(30)])
    for k in range(30):
        v = types.SimpleNamespace(time=0.1 * k, mode=types.SimpleNamespace(label="Mission"), armed=True,
                                  kin=([0.2 * k, 0.0, -1.5], [2.0, 0.0, 0.0], euler[k], None),
                                  commands=[0.3] * 6, target_seq=1, flying_now=None)
        log.sample(v)
    log.event(1.0, "gate 0 (item 1) passed")
    log.close()
    flight = ViewFlight.read(tmp_path / "sitl.jsonl")
    assert len(flight.times) == 30 and flight.labels[0] == "Mission"
    from hexsitl.env.starts import euler_to_quat

    np.testing.assert_allclose(flight.quaternions, euler_to_quat(*np.round(euler, 4).T), atol=1e-9)
    with pytest.raises(SystemExit) as done:
        main(["view", str(tmp_path / "sitl.jsonl"), "--out", str(tmp_path / "j.html")])
    assert done.value.code == 0


def test_replay_run_is_the_evaluation_flight(tmp_path, race):
    from hexsitl.view import replay_run

    rec = read_replay(replay_run(POLICY, tmp_path / "run.html"))
    assert rec["durationSeconds"] == pytest.approx(race.flight.duration, abs=1e-9)
    last = _body_updates(rec, "SetPositionMessage")[-1][1]["position"]
    np.testing.assert_allclose(last, race.flight.positions[-1])


def test_view_command_refuses_bad_input(tmp_path, capsys):
    bad = tmp_path / "x.jsonl"
    bad.write_text("not json\n")
    with pytest.raises(SystemExit) as done:
        main(["view", str(bad), "--out", str(tmp_path / "x.html")])
    assert done.value.code == 2 and "line 1" in capsys.readouterr().err
    with pytest.raises(SystemExit) as done:
        main(["view", POLICY, "--out", str(tmp_path / "x.png")])
    assert done.value.code == 2 and ".html" in capsys.readouterr().err


VISER_BLOCKED = """
import sys
sys.modules["viser"] = None  # as if the view extra were not installed
import hexsitl.view, hexsitl.view.flight, hexsitl.view.scene, hexsitl.cli.view_cmd, hexsitl.ulog_flight
assert "viser" not in [m for m in sys.modules if sys.modules[m] is not None], "viser imported too early"
from hexsitl.errors import ConfigError
from hexsitl.view.deps import require_viser
try:
    require_viser()
except ConfigError as exc:
    print(exc)
"""


def test_viser_loads_only_for_a_view_and_its_absence_names_the_extra():
    import sys

    done = subprocess.run([sys.executable, "-c", VISER_BLOCKED], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "pip install 'hexsitl[view]'" in done.stdout


NO_VIEW_UNASKED = """
import importlib.util, json, socket, sys, threading

started = []
_start = threading.Thread.start


def start(self):  # every thread anyone starts, with the module of what it runs
    target = getattr(self, "_target", None)
    started.append(getattr(target, "__module__", None) or type(self).__module__)
    _start(self)


threading.Thread.start = start
from hexsitl.cli.main import main
from hexsitl.learning import evaluate


def cli(*argv):
    try:
        main(list(argv))
    except SystemExit as exc:
        assert exc.code == 0, (argv, exc.code)


def seen():
    return {"viser": sorted(m for m in sys.modules if m == "viser" or m.startswith("viser.")),
            "view_threads": [m for m in started if m and (m.startswith("viser") or m.startswith("hexsitl.view"))]}


POLICY = sys.argv[1]
assert evaluate(POLICY).flight is not None  # the library path
cli("evaluate", POLICY, "--png", "flight.png", "--json")
if importlib.util.find_spec("pymavlink") is not None:  # a short SITL session with a ground-station link
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    cli("sitl", "--policy", POLICY, "--gcs", f"udpout:127.0.0.1:{port}", "--api", "none", "--speed", "max",
        "--duration", "1")
unasked = seen()
cli("evaluate", POLICY, "--html", "flight.html", "--json")  # asked for: the same check sees viser now
print(json.dumps({"unasked": unasked, "asked": seen()}))
"""


def test_evaluate_and_sitl_load_no_view_unless_asked(tmp_path):
    """`evaluate` (library and CLI) and `sitl` neither import viser nor start a view thread without --html
    (or a view); with --html the same check finds viser loaded and its server's thread, and the replay written."""
    import sys
    from pathlib import Path

    policy = str(Path(POLICY).resolve())
    done = subprocess.run([sys.executable, "-c", NO_VIEW_UNASKED, policy], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path, env={**__import__("os").environ, "HOME": str(tmp_path)})
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    assert seen["unasked"] == {"viser": [], "view_threads": []}
    assert "viser" in seen["asked"]["viser"] and seen["asked"]["view_threads"]  # the check sees both when there
    assert read_replay(tmp_path / "flight.html")["durationSeconds"] == pytest.approx(11.99)


def test_evaluate_html_writes_the_evaluation_flight(tmp_path, race, capsys):
    out = tmp_path / "eval.html"
    with pytest.raises(SystemExit) as done:
        main(["evaluate", POLICY, "--html", str(out), "--json"])
    assert done.value.code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["html"] == str(out) and report["gates"] == race.result.gates
    rec = read_replay(out)
    f = race.flight
    assert rec["durationSeconds"] == pytest.approx(f.duration, abs=1e-9)
    np.testing.assert_allclose(_body_updates(rec, "SetPositionMessage")[-1][1]["position"], f.positions[-1])
    hud = [m for _, m in rec["messages"] if m.get("name") == "/hud"]
    assert hud[0]["props"]["text"] == f"{race.result.gates} gates, lap {race.result.lap_time:.2f} s"
    texts = [m["updates"]["text"] for m in hud if m["type"] == "SceneNodeUpdateMessage"]
    assert [t.split("   ")[-1] for t in texts] == [f"gate {g}" for g in race.targets[resample(f, 25.0)]]
    with pytest.raises(SystemExit) as done:  # an existing file is refused before the flight
        main(["evaluate", POLICY, "--html", str(out)])
    assert done.value.code == 2 and "exists" in capsys.readouterr().err
    with pytest.raises(SystemExit) as done:
        main(["evaluate", POLICY, "--html", str(tmp_path / "eval.png")])
    assert done.value.code == 2 and ".html" in capsys.readouterr().err


def test_evaluate_html_without_viser_names_the_extra(tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "viser", None)  # as if the view extra were not installed
    with pytest.raises(SystemExit) as done:
        main(["evaluate", POLICY, "--html", str(tmp_path / "eval.html")])
    assert done.value.code == 2 and "pip install 'hexsitl[view]'" in capsys.readouterr().err
    assert not (tmp_path / "eval.html").exists()


# ---- browser tier -------------------------------------------------------------------------------------

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
browser = pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH: the browser tier needs Debian's "
                             "chromium (apt-get install chromium); .ci/run installs it")


def screenshot(url: str, out, size=(800, 520), budget_ms: int = 5000):
    """A headless Chromium screenshot (software WebGL) as an (H, W, 3) uint8 array."""
    from PIL import Image

    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           f"--virtual-time-budget={budget_ms}", f"--screenshot={out}", f"--window-size={size[0]},{size[1]}",
           "--hide-scrollbars", url]
    subprocess.run(cmd, capture_output=True, timeout=300, check=False)
    assert out.exists(), f"chromium wrote no screenshot: {' '.join(cmd)}"
    return np.asarray(Image.open(out).convert("RGB"))


def colour_masks(img: np.ndarray) -> dict:
    """Pixels of each drawn thing, by hue (the renderer's lighting and colour space shift exact values)."""
    from matplotlib.colors import rgb_to_hsv

    hsv = rgb_to_hsv(img / 255.0)
    h, s, v = hsv[..., 0] * 360, hsv[..., 1], hsv[..., 2]
    vivid = (s > 0.45) & (v > 0.45)
    return {"gate": vivid & (h > 25) & (h < 45),
            "trail": (s > 0.2) & (v > 0.5) & (h > 50) & (h < 215),
            "cw": vivid & ((h < 12) | (h > 348)),
            "ccw": vivid & (h > 228) & (h < 252)}


@browser
def test_browser_draws_gates_body_and_trail_and_the_body_moves(replay, race, tmp_path):
    url = replay.resolve().as_uri()
    early = screenshot(url + "?t=1.5", tmp_path / "early.png")
    late = screenshot(url + "?t=6.0", tmp_path / "late.png")
    centres = []
    for img in (early, late):
        m = colour_masks(img[:-45])  # the player's bar at the bottom
        assert m["gate"].sum() > 2000, "no gate frames drawn"
        assert m["trail"].sum() > 300, "no trail drawn"
        body = m["cw"] | m["ccw"]
        assert m["cw"].sum() > 15 and m["ccw"].sum() > 15, "no rotors drawn"
        ys, xs = np.nonzero(body)
        centre = np.array([np.median(xs), np.median(ys)])
        near = np.hypot(xs - centre[0], ys - centre[1]) < 50
        assert near.mean() > 0.9  # one compact body (a few blended edge pixels elsewhere at most)
        centres.append(centre)
    f = race.flight
    moved = np.linalg.norm(f.positions[np.searchsorted(f.times, 6.0)] - f.positions[np.searchsorted(f.times, 1.5)])
    assert moved > 1.0  # the flight itself moved that far
    assert np.linalg.norm(centres[1] - centres[0]) > 30, "the body did not move between the two times"


# ---- the live view ---------------------------------------------------------------------------------------

def _circle_state(k: int):
    a = 0.01 * k
    return (0.01 * k, [1.5 * np.cos(a), 1.5 * np.sin(a), -1.5], [np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])


def _wait_for(predicate, what: str):
    import time

    for _ in range(400):  # a poll, not a timing check: up to 20 s for the view's thread to catch up
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"the live view never {what}")


def _feed(view, ks):
    for k in ks:
        t, p, q = _circle_state(k)
        view.update(t, p, q, np.full(6, 0.2 + 0.6 * (k % 2)), "Mission", "policy")


def test_live_view_shows_the_newest_state():
    from hexsitl.view.live import LiveView

    track = __import__("hexsitl.tracks", fromlist=["Track"]).Track.load("circle")
    with LiveView(Airframe.standard(), box=(track.bounds_min, track.bounds_max), rate_hz=20) as view:
        assert view.url.startswith("http://127.0.0.1:")
        view.set_gates([(g.position, g.yaw, g.size) for g in track.gates])
        _feed(view, range(500))
        _, p, q = _circle_state(499)
        _wait_for(lambda: np.allclose(view._body.position, p) and np.allclose(view._body.wxyz, q), "drew the state")
        view.set_gates([(g.position, g.yaw, g.size) for g in track.gates[:2]])
        _wait_for(lambda: len(view._gate_handles) == 2, "dropped the removed gates")
        assert view.redraws < 500  # one redraw per period, not one per update


def live_masks(url: str, out) -> dict:
    """colour_masks of a screenshot of the live page, taken again (up to 4 tries, longer budgets)
    while it shows no scene yet: a live page draws once the server's websocket has pushed it, which
    Chromium's virtual time does not wait for (a poll for the first frame, not a timing check)."""
    for attempt in range(4):
        out.unlink(missing_ok=True)
        masks = colour_masks(screenshot(url, out, budget_ms=4000 * (attempt + 1)))
        if masks["gate"].any():
            break
    return masks


@browser
def test_browser_live_view_draws_and_follows(tmp_path):
    from hexsitl.tracks import Track
    from hexsitl.view.live import LiveView

    track = Track.load("circle")
    with LiveView(Airframe.standard(), box=(track.bounds_min, track.bounds_max)) as view:
        view.set_gates([(g.position, g.yaw, g.size) for g in track.gates])
        centres = []
        for name, ks in (("first", range(0, 150)), ("second", range(150, 320))):
            _feed(view, ks)
            _, p, _ = _circle_state(ks[-1])
            _wait_for(lambda p=p: np.allclose(view._body.position, p) and not view._trail_dirty, "caught up")
            m = live_masks(view.url, tmp_path / f"{name}.png")
            assert m["gate"].sum() > 2000 and m["trail"].sum() > 100
            ys, xs = np.nonzero(m["cw"] | m["ccw"])
            assert m["cw"].sum() > 15 and m["ccw"].sum() > 15, "no rotors drawn"
            centres.append(np.array([np.median(xs), np.median(ys)]))
        assert np.linalg.norm(centres[1] - centres[0]) > 30, "the live body did not move"
