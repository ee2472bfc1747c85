"""PX4 export: the parameter file read back as QGroundControl does, and the effectiveness matrix
rebuilt from it with PX4's own per-rotor formula (not hexsitl's code) equals the airframe's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexsitl.cli.main import main
from hexsitl.errors import ConfigError, ExportError, FileFormatError
from hexsitl.exporters.px4 import Px4Config, export_px4, px4_parameters, read_params_file
from hexsitl.models.airframe import Airframe
from hexsitl.models.genome import random_genome
from hexsitl.models.hover import hover_feasible

#: 5-inch propeller (docs/conventions.md, "Propeller and motor")
K_F, K_M, W_MAX = 1.08e-6, 1.22e-8, 3142.0


def parse_qgc(path) -> dict:
    """Read a .params file like QGC's ParameterManager: skip '#', split on tabs, 5 fields."""
    out = {}
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            continue
        fields = line.split("\t")
        assert len(fields) == 5, line
        vehicle, component, name, value, mav_type = fields
        assert (int(vehicle), int(component)) == (1, 1)
        out[name] = (float(value), int(mav_type))
    return out


def px4_effectiveness(params: dict, dtype=float) -> np.ndarray:
    """PX4 ActuatorEffectivenessRotors: force = CT a, moment = CT (p x a) - CT KM a, per rotor."""
    n = int(params["CA_ROTOR_COUNT"][0])
    cols = []
    for i in range(n):
        get = lambda key, i=i: dtype(params[f"CA_ROTOR{i}_{key}"][0])  # noqa: E731
        p = np.array([get("PX"), get("PY"), get("PZ")], dtype=float)
        a = np.array([get("AX"), get("AY"), get("AZ")], dtype=float)
        a = a / np.linalg.norm(a)
        ct, km = float(get("CT")), float(get("KM"))
        cols.append(np.concatenate([ct * a, ct * np.cross(p, a) - ct * km * a]))
    return np.array(cols).T


def feasible_random_body(seed: int = 7) -> Airframe:
    rng = np.random.default_rng(seed)
    while True:
        body = Airframe.from_genome(random_genome(rng), name="random")
        if hover_feasible(body):
            return body


def all_cw_body() -> Airframe:
    genome = np.array(Airframe.load("hexacopter").genome)
    genome[:, 5] = 1.0  # every rotor clockwise: the yaw moment cannot be balanced
    return Airframe.from_genome(genome, name="allcw")


BODIES = {"hexacopter": lambda: Airframe.load("hexacopter"), "tilted": lambda: Airframe.load("tilted"),
          "random": feasible_random_body, "quadcopter": lambda: Airframe.load("quadcopter")}


@pytest.mark.parametrize("name", sorted(BODIES))
def test_effectiveness_rebuilt_from_file_equals_allocation(name, tmp_path):
    body = BODIES[name]()
    result = export_px4(body, tmp_path / "body.params")
    params = parse_qgc(result.path)
    alloc = np.asarray(body.allocation)
    scale = np.abs(alloc).max()
    # the file holds 9 significant digits: exact for the vehicle's float32 parameters
    np.testing.assert_allclose(px4_effectiveness(params), alloc, rtol=0, atol=1e-8 * scale)
    # what PX4 stores: float32
    np.testing.assert_allclose(px4_effectiveness(params, np.float32), alloc, rtol=0, atol=1e-6 * scale)
    assert result.feasible and result.warnings == ()


def test_file_is_qgc_format(tmp_path):
    body = Airframe.load("hexacopter")
    path = export_px4(body, tmp_path / "hexa.params").path
    lines = path.read_text().splitlines()
    assert lines[0] == "# Onboard parameters for Vehicle 1"
    assert "# Vehicle-Id Component-Id Name Value Type" in lines
    params = parse_qgc(path)
    assert params["CA_AIRFRAME"] == (0.0, 6)  # multirotor, INT32
    assert params["CA_ROTOR_COUNT"] == (6.0, 6)
    expected = {f"CA_ROTOR{i}_{k}" for i in range(6) for k in ("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM")}
    assert set(params) == expected | {"CA_AIRFRAME", "CA_ROTOR_COUNT"}  # numbered from 0
    assert all(t == 9 for n, (v, t) in params.items() if n.startswith("CA_ROTOR") and n != "CA_ROTOR_COUNT")
    assert all(len(n) <= 16 for n in params)  # MAVLink param_id length


def test_standard_hexacopter_closed_form(tmp_path):
    body = Airframe.load("hexacopter")
    params = parse_qgc(export_px4(body, tmp_path / "hexa.params").path)
    for i in range(6):
        angle = i * math.pi / 3
        get = lambda k, i=i: params[f"CA_ROTOR{i}_{k}"][0]  # noqa: E731
        assert get("PX") == pytest.approx(0.24 * math.cos(angle), abs=1e-9)
        assert get("PY") == pytest.approx(0.24 * math.sin(angle), abs=1e-9)
        assert (get("PZ"), get("AX"), get("AY"), get("AZ")) == (0.0, 0.0, 0.0, -1.0)
        assert get("CT") == pytest.approx(K_F * W_MAX**2, rel=1e-8)
        # even arms spin clockwise: KM negative; odd arms counter-clockwise: KM positive
        assert get("KM") == pytest.approx((-1 if i % 2 == 0 else 1) * K_M / K_F, rel=1e-8)


def test_positions_are_relative_to_the_cg(tmp_path):
    body = feasible_random_body()
    assert np.linalg.norm(body.cg) > 1e-3
    params = parse_qgc(export_px4(body, tmp_path / "r.params").path)
    for i in range(body.n_rotors):
        pos = [params[f"CA_ROTOR{i}_{k}"][0] for k in ("PX", "PY", "PZ")]
        np.testing.assert_allclose(pos, body.motor_positions[i] - body.cg, atol=1e-9)


def test_infeasible_body_refused_unless_forced(tmp_path):
    body = all_cw_body()
    with pytest.raises(ExportError, match="cannot hover"):
        export_px4(body, tmp_path / "no.params")
    assert not (tmp_path / "no.params").exists()
    result = export_px4(body, tmp_path / "yes.params", Px4Config(force=True))
    assert not result.feasible and "cannot hover" in result.warnings[0]
    assert "NOT FEASIBLE" in result.path.read_text()
    assert parse_qgc(result.path)["CA_ROTOR_COUNT"] == (6.0, 6)


def test_script_format_has_the_same_values(tmp_path):
    body = Airframe.load("tilted")
    params = parse_qgc(export_px4(body, tmp_path / "t.params").path)
    text = export_px4(body, tmp_path / "t.sh", Px4Config(format="script")).path.read_text()
    lines = [ln.split() for ln in text.splitlines() if ln.startswith("param set-default")]
    assert {ln[2]: float(ln[3]) for ln in lines} == {k: v for k, (v, _) in params.items()}


def test_read_params_file_round_trip_and_errors(tmp_path):
    body = Airframe.load("tilted")
    path = export_px4(body, tmp_path / "t.params", Px4Config(vehicle_id=3)).path
    read = read_params_file(path)
    assert read["CA_ROTOR_COUNT"] == (6.0, 6)
    assert {p.name for p in px4_parameters(body)} == set(read)
    assert path.read_text().splitlines()[0] == "# Onboard parameters for Vehicle 3"
    bad = tmp_path / "bad.params"
    bad.write_text("# header\n1\t1\tCA_AIRFRAME\t0\n")
    with pytest.raises(FileFormatError, match="line 2"):
        read_params_file(bad)


def test_config_is_checked():
    with pytest.raises(ConfigError):
        Px4Config(vehicle_id=0)
    with pytest.raises(ConfigError):
        Px4Config(format="ulog")


def _run_cli(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    out = capsys.readouterr()
    return exit_info.value.code, out.out, out.err


def test_cli_writes_file(tmp_path, capsys):
    code, out, _ = _run_cli(["export", "px4", "hexacopter", "--out", str(tmp_path / "h.params")], capsys)
    assert code == 0 and "6 rotors" in out
    assert parse_qgc(tmp_path / "h.params")["CA_ROTOR_COUNT"] == (6.0, 6)


def test_cli_refuses_infeasible_body_with_one_line(tmp_path, capsys):
    model = all_cw_body().save(tmp_path / "allcw.toml")
    out_file = tmp_path / "allcw.params"
    code, _, err = _run_cli(["export", "px4", str(model), "--out", str(out_file)], capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: ") and "--force" in err
    assert not out_file.exists()
    code, _, err = _run_cli(["export", "px4", str(model), "--out", str(out_file), "--force"], capsys)
    assert code == 0 and err.startswith("warning: ") and out_file.exists()


def test_cli_bad_model_one_line(tmp_path, capsys):
    code, _, err = _run_cli(["export", "px4", "no_such_body", "--out", str(tmp_path / "x.params")], capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: ")
