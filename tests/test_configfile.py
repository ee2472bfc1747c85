"""The config-file and enum parse bases (hexsitl.configfile, hexsitl.enums) and config ranges: round trips, refusals."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import pytest

from hexsitl.configfile import ConfigFile
from hexsitl.enums import ParseEnum
from hexsitl.errors import ConfigError, ConfigFileError, FileFormatError, OutputError
from hexsitl.evolution.config import PRESETS, EvolutionConfig
from hexsitl.exporters.fmu import FmuKind
from hexsitl.exporters.px4 import Px4Format
from hexsitl.learning.config import TrainConfig
from hexsitl.models.dynamics import Physics
from hexsitl.models.hover import HoverMode


@dataclass(frozen=True)
class Sample(ConfigFile):
    KIND: ClassVar[str] = "sample"
    HEADER: ClassVar[str] = "# a sample\n"
    FILE_KEYS: ClassVar[dict[str, str]] = {"lambda_": "lambda"}

    size: int = 1
    lambda_: int = 2
    widths: tuple = (3, 4)
    budget: float | None = 2.5

    def __post_init__(self):
        if self.size < 0:
            raise ConfigError(f"size must be >= 0, got {self.size}")
        object.__setattr__(self, "widths", tuple(self.widths))


def test_a_config_round_trips_through_its_file_with_header_file_keys_and_lists(tmp_path):
    cfg = Sample(size=5, lambda_=7, widths=(1, 2, 3), budget=None)
    path = cfg.save(tmp_path / "deep" / "sample.toml")
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# a sample\n") and "lambda = 7" in text and "widths = [" in text
    assert "budget" not in text  # TOML has no null: left out, read back as None
    assert Sample.load(path) == cfg
    assert Sample.from_dict(cfg.to_dict()) == cfg
    assert sorted(p.name for p in path.parent.iterdir()) == ["sample.toml"]  # no temporary left


def test_an_unknown_key_is_refused_naming_the_key_and_from_a_file_the_file(tmp_path):
    with pytest.raises(ConfigError, match=r"^colour: unknown key; allowed keys: budget, lambda, size, widths$"):
        Sample.from_dict({"colour": "red"})
    path = tmp_path / "bad.toml"
    path.write_text("size = 1\ncolour = 'red'\n")
    with pytest.raises(ConfigFileError, match=r"bad\.toml: colour: unknown key") as info:
        Sample.load(path)
    assert isinstance(info.value, ConfigError) and isinstance(info.value, FileFormatError)
    assert info.value.field == "colour" and info.value.path == str(path)


def test_a_bad_value_or_table_in_a_file_names_the_file(tmp_path):
    path = tmp_path / "neg.toml"
    path.write_text("size = -1\n")
    with pytest.raises(ConfigFileError, match=r"neg\.toml: size must be >= 0, got -1"):
        Sample.load(path)
    with pytest.raises(ConfigError, match="a sample config must be a table"):
        Sample.from_dict([1, 2])


def test_a_save_onto_a_folder_is_refused_and_the_folder_stays(tmp_path):
    (tmp_path / "s.toml").mkdir()
    with pytest.raises(OutputError, match="is a folder"):
        Sample().save(tmp_path / "s.toml")
    assert (tmp_path / "s.toml").is_dir() and sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_the_three_configs_round_trip_through_their_files(tmp_path):
    for i, cfg in enumerate([*PRESETS.values(), TrainConfig(), TrainConfig(steps=None, minutes=1.5, tensorboard="tb")]):
        path = cfg.save(tmp_path / f"c{i}.toml")
        assert type(cfg).load(path) == cfg
    assert (tmp_path / "c0.toml").read_text().startswith("# hexsitl evolution config\n")
    assert EvolutionConfig.load(tmp_path / "c0.toml").lambda_ == PRESETS["quick"].lambda_


@pytest.mark.parametrize("kind, text, words", [
    (Physics, "fast", "unknown physics 'fast'; choose 'paper' or 'realistic'"),
    (HoverMode, "up", "unknown hover mode 'up'; choose 'free', 'level' or 'reference'"),
    (FmuKind, "x", "unknown FMU kind 'x'; choose 'cs', 'me' or 'both'"),
    (Px4Format, 3, "unknown PX4 format 3; choose 'params' or 'script'"),
])
def test_every_choice_enum_parses_its_values_and_members_and_refuses_the_rest(kind, text, words):
    assert issubclass(kind, ParseEnum)
    for member in kind:
        assert kind.parse(member.value) is member and kind.parse(member) is member
    with pytest.raises(ConfigError) as info:
        kind.parse(text)
    assert str(info.value) == words


@pytest.mark.parametrize("margin", [(1e300, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, float("nan")), (101.0, 0, 0)])
def test_a_training_refuses_an_out_of_bounds_margin_outside_0_to_100_m(margin):
    with pytest.raises(ConfigError, match=r"bounds_margin must be 3 margins in \[0, 100\] m"):
        TrainConfig(bounds_margin=margin)
    assert TrainConfig(bounds_margin=(100.0, 0.0, 4.5)).bounds_margin == (100.0, 0.0, 4.5)
