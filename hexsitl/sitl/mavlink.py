"""The MAVLink 2 dialect hexsitl speaks (pymavlink's generated `common`), loaded lazily."""

from __future__ import annotations

from functools import cache

from hexsitl.errors import require

#: identity of the simulated vehicle (docs/conventions.md, "MAVLink vehicle conventions")
SYSTEM_ID = 1
COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1


@cache
def dialect():
    """The pymavlink MAVLink 2 `common` dialect module (raises MissingExtraError without pymavlink)."""
    return require("pymavlink.dialects.v20.common", "sitl")
