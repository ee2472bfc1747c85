"""`hexsitl bench ...`: throughput benchmarks (`bench sim`: the batched simulator against its peers)."""

from __future__ import annotations

import json
import os
import sys

import click


@click.group()
def bench():
    """Measure hexsitl's throughput."""


@bench.command("sim")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--quick", is_flag=True, help="Small batches and short repeats (seconds, not minutes).")
@click.option("--no-peers", is_flag=True, help="Measure hexsitl only.")
@click.option("--peer-python", default=lambda: os.environ.get("HEXSITL_BENCH_PYTHON", sys.executable),
              show_default="this interpreter or $HEXSITL_BENCH_PYTHON",
              help="Interpreter that has the peers (l2f, crazyflow, rotorpy) installed.")
def sim(as_json, quick, no_peers, peer_python):
    """Body-steps/s of the batched simulator for several batch sizes, physics and thread counts."""
    from hexsitl.bench.throughput import PEERS, BenchConfig, format_table, run

    make = BenchConfig.quick if quick else BenchConfig
    config = make(peers=() if no_peers else PEERS, peer_python=peer_python)
    report = run(config, progress=None if as_json else (lambda s: click.echo(s, err=True)))
    click.echo(json.dumps(report, indent=2) if as_json else format_table(report))
