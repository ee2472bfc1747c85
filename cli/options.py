"""Option types and options shared by the commands: finite ranged numbers, seeds, --force."""

from __future__ import annotations

import math
from pathlib import Path

import click

from hexsitl import layout
from hexsitl.atomic import output_folder
from hexsitl.errors import RunStoreError

#: the suffix of the PNG figures the commands write
PNG = (".png",)

#: seeds of numpy, torch and SB3: 0 .. 2**32 - 1
SEED = click.IntRange(0, 2**32 - 1)


class Finite(click.FloatRange):
    """A FloatRange that also refuses NaN and infinities (which pass every comparison or bound)."""

    name = "finite float"

    def convert(self, value, param, ctx):
        rv = click.types.FLOAT.convert(value, param, ctx)
        if not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number.", param, ctx)
        return super().convert(rv, param, ctx)


#: a physics step in s: positive and at most 0.1 s (the motors' lag is 0.04 s, hexsitl steps 0.01 s;
#: a longer step no longer resolves the motors and the explicit integrators diverge)
STEP_SECONDS = Finite(0, 0.1, min_open=True)
#: integrator steps per physics step
SUBSTEPS = click.IntRange(1, 1000)


def force_option(what: str):
    """--force: replace an existing output (`what` names it) instead of refusing."""
    return click.option("--force", is_flag=True, help=f"Replace {what} if it exists (default: refuse).")


def start_new(out: Path, force: bool, create, kind: str, marker: str = layout.RUN_STORE) -> None:
    """Create a resumable folder at `out` in full or not at all: `create(folder)` writes a
    temporary sibling, renamed to `out` when complete. A folder holding `kind` (its `marker`
    file) or anything else is refused unless `force`."""
    if (out / marker).exists() and not force:
        raise RunStoreError(f"{out} already holds {kind}; continue it with --resume {out} "
                            "(or add --force to replace it)")
    with output_folder(out, force=force) as tmp:
        create(tmp)
