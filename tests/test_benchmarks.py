"""The benchmark scripts run (speed itself is measured there and printed, never asserted here)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _run(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BENCHMARKS / script), *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("script", ["bench_hover.py", "bench_build.py"])
def test_help(script):
    res = _run(script, "--help")
    assert res.returncode == 0, res.stderr
    assert "usage:" in res.stdout and "--json" in res.stdout


def test_bench_hover_prints_a_row_per_body():
    res = _run("bench_hover.py", "--repeats", "2", "--random", "1", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["repeats"] == 2
    names = [r["body"] for r in out["rows"]]
    assert names[:3] == ["hexacopter", "tilted", "quadcopter"] and len(names) == 4
    for row in out["rows"]:
        assert {"hover_median_ms", "hover_p95_ms", "feasible_median_ms", "feasible_p95_ms"} <= set(row)
        assert all(row[k] >= 0 for k in row if k.endswith("_ms"))  # figures exist; their size is not judged


def test_bench_hover_refuses_bad_arguments():
    res = _run("bench_hover.py", "--repeats", "0")
    assert res.returncode == 2 and "--repeats" in res.stderr
