"""Reading TOML files people edit: one place that turns read and syntax errors into FileFormatError."""

from __future__ import annotations

import sys
from pathlib import Path

from hexsitl.errors import FileFormatError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path) -> dict:
    """The table of the TOML file `path` (UTF-8), or FileFormatError naming the file and the problem."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(path, None, f"cannot read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise FileFormatError(path, None, f"not valid TOML ({exc})") from None
