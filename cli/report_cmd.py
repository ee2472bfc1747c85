"""`hexsitl report`: figures and one self-contained HTML page for one or more evolution runs."""

from __future__ import annotations

from pathlib import Path

import click

from hexsitl.atomic import output_folder
from hexsitl.cli.options import force_option


@click.command()
@click.argument("runs", nargs=-1, required=True, metavar="RUN [RUN ...]",
                type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="New folder for index.html, the PNG figures and report.json (written in full at the end).")
@force_option("the --out folder")
@click.option("--dpi", type=click.IntRange(30, 600), default=100, show_default=True, help="PNG resolution.")
@click.option("--window", type=click.IntRange(1), help="Smoothing window of the reward curves in episodes "
              "(default: each run's dynamics_window, capped at a tenth of the episodes).")
@click.option("--optimal", "optimal", type=click.Choice(["off", "cached", "solve"]), default="solve",
              show_default=True, help="Each body's optimal fitness beside its policies' gates: solve the missing "
              "ones (a few bodies per run; cached in hexsitl's cache of optima), cached values only, or off.")
def report(runs, out, force, dpi, window, optimal):
    """Report evolution runs: fitness, diversity and learning dynamics over generations (bands
    across runs of a track), the best bodies, and reward curves of best body vs baseline.

    Runs may still be going; the report shows what is recorded.
    """
    from hexsitl.reports.report import write_report

    with output_folder(out, force=force, protect=runs) as tmp:
        files = write_report(runs, tmp, dpi=dpi, window=window, optimal=optimal)
    click.echo(f"wrote {out / files.html.name} ({len(files.figures)} figures, {files.data.name})")
