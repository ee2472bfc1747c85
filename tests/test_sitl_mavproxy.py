"""The same flight as test_sitl_mavlink's, with MAVProxy (the pip package) as the ground station.

MAVProxy runs headless with its commands written to its standard input (`wp load`, `arm
throttle`, `takeoff`, `mode N`); a pymavlink listener on MAVProxy's `--out` port checks what the
vehicle reports through it. The vehicle identifies as PX4, so MAVProxy takes PX4's mode map
(`MISSION`, `LOITER`, ... in its mode list); its `mode NAME` command for PX4 fails inside
pymavlink 2.4.50 (`set_mode_px4` packs the map's tuple: struct.error), and `mode NUMBER` sends the
number as base_mode, so modes are set as PX4 users of MAVProxy do it, with the command itself:
`long DO_SET_MODE 1 4 4` (custom mode enabled, main AUTO, sub MISSION).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("pymavlink")
MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
if not Path(MAVPROXY).exists():
    pytest.skip("MAVProxy is not installed (pip install MAVProxy)", allow_module_level=True)
sys.path.insert(0, str(Path(__file__).parent / "fixtures"))

from sitl_gcs import Gcs, free_port, run_sitl, stop  # noqa: E402

from hexsitl.sitl.geo import Home  # noqa: E402
from hexsitl.sitl.params import PARAMS  # noqa: E402
from hexsitl.tracks import load_track  # noqa: E402

pytestmark = pytest.mark.integration
MODE = {"mission": "long DO_SET_MODE 1 4 4", "hold": "long DO_SET_MODE 1 4 3", "land": "long DO_SET_MODE 1 4 6"}


def write_waypoints(path: Path, track, home: Home) -> None:
    """QGC WPL 110 file of the track's gates (relative altitude frame 3, yaw in param4)."""
    lines = ["QGC WPL 110"]
    for i, g in enumerate(track.gates):
        lat, lon, _ = home.to_global(g.position)
        lines.append(f"{i}\t0\t3\t16\t0\t{g.size / 2:g}\t0\t{math.degrees(g.yaw):.6f}\t{lat:.8f}\t{lon:.8f}\t"
                     f"{-g.position[2]:.3f}\t1")
    path.write_text("\n".join(lines) + "\n")


class MavProxy:
    def __init__(self, master_port: int, out_port: int, cwd: Path):
        self.proc = subprocess.Popen(
            [MAVPROXY, f"--master=udpin:127.0.0.1:{master_port}", f"--out=udpout:127.0.0.1:{out_port}", "--no-state",
             "--target-system=1", "--target-component=1", "--default-modules=param,wp,mode,arm,cmdlong,misc"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1, cwd=cwd)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def wait_for(self, text: str, timeout: float = 15.0) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.lines):
                if text in line:
                    return line
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {text!r}; last lines: {self.lines[-15:]}")

    def close(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def test_mavproxy_flow(tmp_path):
    wp = tmp_path / "circle.waypoints"
    write_waypoints(wp, load_track("circle"), Home())
    out_port = free_port()
    with run_sitl() as (proc, port, _):
        observer = Gcs(out_port)
        mp = MavProxy(port, out_port, tmp_path)
        try:
            hb = observer.heartbeat(timeout=40)
            assert (hb.type, hb.autopilot) == (13, 12)  # HEXAROTOR, PX4
            mp.wait_for("Detected vehicle 1:1", 20)
            mp.send("mode")  # no argument: MAVProxy lists the mode names of the autopilot it detected
            assert {"MISSION", "LOITER", "RTL", "LAND", "TAKEOFF"} <= set(
                mp.wait_for("Available modes:").split(":", 1)[1].replace(",", " ").split())
            mp.send("param fetch")
            mp.wait_for(f"Received {len(PARAMS)} parameters", 20)
            mp.send("param show MIS_TAKEOFF_ALT")
            assert mp.wait_for("MIS_TAKEOFF_ALT ").split()[-1] == "2.5"
            mp.send(f"wp load {wp}")
            mp.wait_for("MISSION_ACK: TYPE_MISSION: ACCEPTED")
            mp.send("arm throttle")
            mp.wait_for("ARMED")
            mp.send("takeoff 2")
            mp.wait_for("NAV_TAKEOFF: ACCEPTED")
            # at --speed max the climb can end between two heartbeats (Takeoff never seen): judge the
            # takeoff by the altitude it reaches, then the Hold that follows it
            assert observer.recv("GLOBAL_POSITION_INT", 20, lambda p: p.relative_alt > 1800) is not None
            assert observer.wait_mode(3, armed=True, timeout=20) is not None  # takeoff done: Hold
            time.sleep(0.3)
            pos = observer.recv("GLOBAL_POSITION_INT", 5)
            assert pos.relative_alt / 1000 == pytest.approx(2.0, abs=0.2)
            mp.send(MODE["mission"])
            reached = []
            end = time.monotonic() + 30
            while len(reached) < 4 and time.monotonic() < end:
                msg = observer.recv("MISSION_ITEM_REACHED", 2.0)
                if msg is not None:
                    reached.append(msg.seq)
            assert reached[:4] == [0, 1, 2, 3]
            mp.send(MODE["hold"])
            assert observer.wait_mode(3, armed=True) is not None
            mp.send(MODE["land"])
            mp.wait_for("DISARMED", 30)
            assert observer.wait_disarmed(10) is not None
        finally:
            mp.close()
            observer.close()
        err = stop(proc)
    assert "handler errors 0" in err
