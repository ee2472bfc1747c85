"""Tests of the evolution configuration: presets, overrides, validation and the exact TOML round trip."""

from __future__ import annotations

import pytest

from hexsitl.errors import ConfigError, FileFormatError
from hexsitl.evolution.config import PRESETS, Backend, EvolutionConfig, ExecutionConfig


def test_presets():
    quick, paper = PRESETS["quick"], PRESETS["paper"]
    assert (quick.mu, quick.lambda_, quick.generations, quick.physics) == (4, 4, 2, "paper")
    assert (paper.mu, paper.lambda_, paper.generations, paper.steps) == (24, 24, 40, 250_000_000)
    for cfg in (quick, paper):
        assert cfg.tournament_size == 3 and cfg.mutation_sigma == 0.05 and cfg.fresh_seeds == 3
        assert cfg.hover_mode == "free" and not cfg.train_infeasible and cfg.baseline == "hexacopter"
    # the paper's trainings per run: 24 + 40 * 24 bodies, plus 1 baseline and 2 * 3 fresh seeds
    assert paper.total_trainings == 24 + 40 * 24 + 1 + 6
    assert EvolutionConfig.preset_config("paper", steps=1000, mu=None).steps == 1000
    assert EvolutionConfig() == quick.replace(preset="quick")


def test_toml_round_trip_is_exact(tmp_path):
    cfg = PRESETS["paper"].replace(track="figure8", mutation_sigma=0.1 / 3, seed=2**40,
                                   train_options={"n_envs": 256, "learning_rate": 3e-4,
                                                  "net_arch": [64, 64]}, **{"lambda": 12})
    path = cfg.save(tmp_path / "c.toml")
    assert "lambda = 12" in path.read_text()
    back = EvolutionConfig.load(path)
    assert back == cfg and back.lambda_ == 12 and back.mutation_sigma == 0.1 / 3
    assert back.train_options_dict == {"learning_rate": 3e-4, "n_envs": 256, "net_arch": [64, 64]}
    assert EvolutionConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("change, words", [
    ({"mu": 0}, "mu must be >= 1"),
    ({"lambda": 0}, "lambda must be >= 1"),
    ({"steps": 2.5}, "steps must be an integer"),
    ({"physics": "quantum"}, "unknown physics"),
    ({"mutation_sigma": 0.0}, "mutation_sigma"),
    ({"hover_mode": "upside-down"}, "hover_mode"),
    ({"propeller": "9in"}, "unknown propeller"),
    ({"n_arms": 2}, "n_arms"),
    ({"evaluator": "no_colon"}, "module:function"),
    ({"train_options": {"seed": 3}}, "evolution field"),
    ({"seed": -1}, "seed"),
    ({"colour": "red"}, "unknown evolution setting"),
])
def test_invalid_settings_fail_at_construction(change, words):
    with pytest.raises(ConfigError, match=words):
        PRESETS["quick"].replace(**change)


def test_unknown_key_in_file_names_file_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('track = "circle"\nmuu = 3\n')
    with pytest.raises(FileFormatError, match=r"bad\.toml: muu: unknown key"):
        EvolutionConfig.load(path)
    path.write_text("mu = [")
    with pytest.raises(FileFormatError, match="not valid TOML"):
        EvolutionConfig.load(path)


def test_execution_config():
    assert ExecutionConfig().backend is Backend.LOCAL
    assert ExecutionConfig(workers=3).resolved_workers(threads=1) == 3
    assert ExecutionConfig().resolved_workers(threads=1) >= 1
    assert ExecutionConfig(backend="ray", address="auto").address == "auto"
    with pytest.raises(ConfigError, match="--address needs --backend ray"):
        ExecutionConfig(address="auto")
    with pytest.raises(ConfigError, match="unknown backend"):
        ExecutionConfig(backend="slurm")


def test_the_lab_preset_is_sized_from_the_measurements_in_the_docs():
    from hexsitl.evolution.config import EvolutionConfig

    lab = EvolutionConfig.preset_config("lab")
    assert (lab.preset, lab.mu, lab.lambda_, lab.generations) == ("lab", 4, 4, 4)
    assert (lab.steps, lab.inherit_steps, lab.fresh_seeds, lab.fresh_initial_best) == (8_000_000, 2_000_000, 6, True)
    assert lab.train_options_dict == {"keep_best_every": 1_000_000, "random_gate": 0.75}
    assert not lab.inherit and lab.init == "random"  # the paper's method unless asked
    assert lab.total_trainings == 4 + 1 + 16 + 18
    assert lab.total_steps == (4 + 1 + 16 + 18) * 8_000_000
    warm = lab.replace(inherit=True)
    assert warm.total_steps == (4 + 1 + 18) * 8_000_000 + 16 * 2_000_000
    assert EvolutionConfig.from_dict(warm.to_dict()) == warm


def test_new_fields_are_validated():
    import pytest

    from hexsitl.errors import ConfigError
    from hexsitl.evolution.config import EvolutionConfig

    for bad in (dict(inherit="yes"), dict(inherit_steps=0), dict(repeats=0), dict(init="around:"),
                dict(init="hexacopter"), dict(init_mutations=0), dict(fresh_initial_best=1)):
        with pytest.raises(ConfigError):
            EvolutionConfig(**bad)
