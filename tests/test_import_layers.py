"""hexsitl's import picture: every import of hexsitl's own code runs downwards, those inside functions too.

Floors, bottom up: the core (models, tracks, observation, actions, errors, ...), the simulator and
the env, the policy package, learning, the exporters and the time-optimal planner (which reads a
training folder's body and track, and which the SITL's optimal pilot flies), the SITL, the applications (evolution,
reports, the demo, the viewer, benchmarks), the CLI. A module may import its own floor or any
below; the test reads every file's imports with `ast` (module level, in functions and under
TYPE_CHECKING alike), so a back-arrow hidden in a function fails here.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: floor of each part of hexsitl (installed names: models/ is hexsitl.models, ...); unlisted: the core, 0
FLOORS = {"simulator": 1, "env": 1, "flight": 1, "metrics": 1, "policy": 2, "learning": 3, "exporters": 4,
          "sitl": 5, "evolution": 6, "reports": 6, "view": 6, "optimal": 4, "demo": 6, "bench": 6,
          "ulog_flight": 5, "cli": 7, "__main__": 8}  # ulog_flight: beside the SITL (its recorder writes with it)
SOURCES = ("hexsitl", "models", "tracks", "exporters", "cli")


def part_of(path: Path) -> str:
    """The part of hexsitl a source file belongs to (hexsitl/sitl/vehicle.py -> "sitl")."""
    rel = path.relative_to(ROOT).parts
    return rel[1].removesuffix(".py") if rel[0] == "hexsitl" else rel[0]


def own_imports(path: Path):
    """(line, module) of every absolute import of hexsitl.* in the file."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            if name.startswith("hexsitl.") and name.count(".") >= 1:
                yield node.lineno, name


def test_every_import_of_hexsitl_runs_downwards():
    files = [f for d in SOURCES for f in sorted((ROOT / d).rglob("*.py"))]
    assert len(files) > 100  # the whole source tree was read
    upward = []
    for f in files:
        part = part_of(f)
        for line, name in own_imports(f):
            target = name.split(".")[1]
            if target != part and FLOORS.get(target, 0) > FLOORS.get(part, 0):
                upward.append(f"{f.relative_to(ROOT)}:{line} ({part}) imports {name}")
    assert not upward, "imports running upwards:\n" + "\n".join(upward)


def test_the_check_sees_an_import_hidden_in_a_function(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from hexsitl.sitl.vehicle import Vehicle\n    return Vehicle\n")
    assert list(own_imports(src)) == [(2, "hexsitl.sitl.vehicle")]
