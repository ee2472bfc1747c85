"""`hexsitl export ...`: a group whose formats (onnx, fmu, px4, mjcf) live one per module."""

from __future__ import annotations

import importlib

import click

FORMATS = {
    "onnx": "hexsitl.cli.export_onnx:onnx_cmd",
    "fmu": "hexsitl.cli.export_fmu:fmu_cmd",
    "px4": "hexsitl.cli.export_px4:px4_cmd",
    "mjcf": "hexsitl.cli.export_mjcf:mjcf_cmd",
}


class _Formats(click.Group):
    def list_commands(self, ctx):
        return sorted(n for n, t in FORMATS.items() if importlib.util.find_spec(t.split(":")[0]))

    def get_command(self, ctx, name):
        if name not in FORMATS or not importlib.util.find_spec(FORMATS[name].split(":")[0]):
            return None
        module, attr = FORMATS[name].split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=_Formats)
def export():
    """Export policies (ONNX), bodies (FMU, MuJoCo MJCF) and PX4 airframe parameters."""
