"""`hexsitl export onnx DIR --out policy.onnx`: a self-describing ONNX controller (or a C header)."""

from __future__ import annotations

import click


@click.command("onnx")
@click.argument("run_dir", type=click.Path())
@click.option("--out", "out_path", type=click.Path(), required=True)
@click.option("--opset", type=int, default=17, show_default=True)
@click.option("--format", "fmt", type=click.Choice(["onnx", "c-header"]), default="onnx", show_default=True,
              help="c-header: weights + inference + observation builder for microcontrollers.")
def onnx_cmd(run_dir, out_path, opset, fmt):
    """Export the trained policy in RUN_DIR (normalisation and action mapping folded in)."""
    if fmt == "onnx":
        from hexsitl.exporters.onnx_export import export_onnx

        path = export_onnx(run_dir, out_path, opset)
    else:
        from hexsitl.exporters.c_header import export_c_header

        path = export_c_header(run_dir, out_path)
    click.echo(f"wrote {path}")
