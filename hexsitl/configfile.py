"""Config records as TOML files: one dict round trip that refuses unknown keys, and atomic save/load.

`ConfigFile` is a mixin for frozen dataclasses (evolution, training and comparison configs)::

    @dataclass(frozen=True)
    class MyConfig(ConfigFile):
        KIND = "my"                       # named in messages: "a my config must be a table"
        HEADER = "# hexsitl my config\n"  # first line(s) of the saved file
        size: int = 1

The rules every such file follows:

* `to_dict` gives the file's table (the default: every field, tuples as lists, under its file
  key, `FILE_KEYS` renaming fields whose name is not a good key, such as ``lambda_``);
  subclasses override it for fields that need another shape.
* `from_dict` refuses a key that is no field with ConfigError naming the key (and, from a
  file, the file: then it is a ConfigFileError, also a FileFormatError).
* TOML has no null: a field whose value is None is left out of the file, and a field that may
  be None (annotated ``... | None``) reads as None when the file leaves it out.
* `save` writes through `hexsitl.atomic.write_text` (a reader never sees half a file);
  `load` reads through `hexsitl.tomlio.read_toml` and turns every invalid value into a
  ConfigFileError naming the file.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import tomli_w

from hexsitl.atomic import write_text
from hexsitl.errors import ConfigError, ConfigFileError
from hexsitl.tomlio import read_toml

C = TypeVar("C", bound="ConfigFile")


def _plain(value: Any) -> Any:
    """`value` with tuples turned into lists (recursively), as TOML writes them."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _fields(cls: type) -> tuple[dataclasses.Field, ...]:
    """The dataclass fields of a ConfigFile subclass."""
    return dataclasses.fields(cls)


def _nullable(field: dataclasses.Field) -> bool:
    """True when the field's annotation admits None (``X | None``)."""
    kind = field.type if isinstance(field.type, str) else repr(field.type)
    return "None" in (part.strip() for part in kind.replace("Optional[", "None|").split("|"))


class ConfigFile:
    """Mixin of a frozen dataclass saved as a TOML file (see the module docstring for the rules)."""

    #: what the config is, in messages ("evolution", "training", ...)
    KIND: ClassVar[str] = "config"
    #: comment lines written before the table (ending in a newline), or ""
    HEADER: ClassVar[str] = ""
    #: field name -> key in the file, where they differ
    FILE_KEYS: ClassVar[dict[str, str]] = {}

    @classmethod
    def file_keys(cls) -> dict[str, str]:
        """File key -> field name of every field."""
        return {cls.FILE_KEYS.get(f.name, f.name): f.name for f in _fields(cls)}

    def to_dict(self) -> dict:
        """The config as the file's table (plain lists and scalars; None values included)."""
        return {self.FILE_KEYS.get(f.name, f.name): _plain(getattr(self, f.name))
                for f in _fields(type(self))}

    @classmethod
    def from_dict(cls: type[C], data: Any, source=None) -> C:
        """Inverse of `to_dict`; an unknown key raises ConfigError (ConfigFileError naming `source`)."""
        if not isinstance(data, dict):
            _raise(source, None, f"a {cls.KIND} config must be a table")
        known = cls.file_keys()
        kwargs = {}
        for key, value in data.items():
            if key not in known:
                _raise(source, key, f"unknown key; allowed keys: {', '.join(sorted(known))}")
            kwargs[known[key]] = value
        return cls(**kwargs)

    def to_toml(self) -> str:
        """The saved text: HEADER, then the table without its None values."""
        return self.HEADER + tomli_w.dumps({k: v for k, v in self.to_dict().items() if v is not None})

    def save(self, path) -> Path:
        """Write this config as TOML atomically (exact round trip through `load`); returns the path."""
        return write_text(path, self.to_toml())

    @classmethod
    def load(cls: type[C], path) -> C:
        """The config saved at `path`; ConfigFileError naming the file for any key or value it refuses."""
        path = Path(path)
        data = read_toml(path)
        known = cls.file_keys()
        for f in _fields(cls):
            key = next(k for k, name in known.items() if name == f.name)
            if _nullable(f) and key not in data:
                data[key] = None
        try:
            return cls.from_dict(data, source=path)
        except ConfigFileError:
            raise
        except (ConfigError, TypeError) as exc:
            raise ConfigFileError(path, None, str(exc)) from None


def _raise(source, key: str | None, problem: str):
    if source is not None:
        raise ConfigFileError(source, key, problem)
    raise ConfigError(f"{key}: {problem}" if key else problem)


__all__ = ["ConfigFile"]
