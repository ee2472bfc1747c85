"""Benchmark of the batched simulator: body-steps/s against l2f, crazyflow and RotorPy.

Usage: python benchmarks/bench_sim.py [--json] [--quick] [--no-peers] [--peer-python PATH]
(the same as `hexsitl bench sim`; `make bench` runs it). The measuring code is
`hexsitl.benchmark`; peers run one per subprocess from `hexsitl/bench_peers.py`.
"""

from __future__ import annotations

from hexsitl.benchmark import main

if __name__ == "__main__":
    main()
