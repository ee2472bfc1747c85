"""Enums for modes and choices: `ParseEnum.parse` turns a user's text (or a member) into a member or a ConfigError."""

from __future__ import annotations

from enum import Enum
from typing import ClassVar, TypeVar

from hexsitl.errors import ConfigError

E = TypeVar("E", bound="ParseEnum")


class ParseEnum(str, Enum):
    """A string enum whose `parse` accepts a member or its value and refuses anything else in one line.

    Subclasses name what they choose for the message: ``class Physics(ParseEnum, what="physics")``
    refuses "fast" with "unknown physics 'fast'; choose 'paper' or 'realistic'". Aliases (such as
    a ``default`` member) are accepted but not listed.
    """

    _what: ClassVar[str]

    def __init_subclass__(cls, what: str = "", **kwargs):
        super().__init_subclass__(**kwargs)
        cls._what = what or cls.__name__

    @classmethod
    def choices(cls) -> str:
        """The values to choose from, as "'a', 'b' or 'c'"."""
        names = [repr(m.value) for m in cls]
        return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"

    @classmethod
    def parse(cls: type[E], value) -> E:
        """The member for `value` (a member or its string value), else ConfigError listing the choices."""
        if isinstance(value, cls):
            return cls(value.value)
        try:
            return cls(str(value))
        except ValueError:
            raise ConfigError(f"unknown {cls._what} {value!r}; choose {cls.choices()}") from None


__all__ = ["ParseEnum"]
