"""`hexsitl export onnx DIR --out policy.onnx`: a self-describing ONNX controller (or a C header)."""

from __future__ import annotations

import click

from hexsitl.atomic import output_file
from hexsitl.cli.options import force_option

SUFFIXES = {"onnx": (".onnx",), "c-header": (".h",)}


@click.command("onnx")
@click.argument("run_dir", type=click.Path())
@click.option("--out", "out_path", type=click.Path(dir_okay=False), required=True,
              help="Output file: policy.onnx (or policy.h with --format c-header).")
@force_option("the --out file")
@click.option("--opset", type=click.IntRange(min=13), default=17, show_default=True,
              help="ONNX opset (13 up to what the installed onnx package knows).")
@click.option("--format", "fmt", type=click.Choice(["onnx", "c-header"]), default="onnx", show_default=True,
              help="c-header: weights + inference + observation builder for microcontrollers.")
def onnx_cmd(run_dir, out_path, force, opset, fmt):
    """Export the trained policy in RUN_DIR (normalisation and action mapping folded in)."""
    with output_file(out_path, force=force, suffixes=SUFFIXES[fmt]) as tmp:
        if fmt == "onnx":
            from hexsitl.exporters.onnx_export import export_onnx

            export_onnx(run_dir, tmp, opset)
        else:
            from hexsitl.exporters.c_header import export_c_header

            export_c_header(run_dir, tmp)
    click.echo(f"wrote {out_path}")
