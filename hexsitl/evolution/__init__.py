"""Evolution of multirotor bodies with PPO in the loop: the paper's (mu + lambda) ES, a resumable run store, backends.

Entry points: `evolve(config, run_dir)`, `resume(run_dir)`, `RunStore.open(run_dir)`,
`summarise(run_dir)`, `export_best(run_dir, out_dir)`; see docs/evolution.md.
"""

from __future__ import annotations

from hexsitl.lazy import lazy_getattr

_LAZY = {
    "EvolutionConfig": "hexsitl.evolution.config",
    "ExecutionConfig": "hexsitl.evolution.config",
    "Backend": "hexsitl.evolution.config",
    "Preset": "hexsitl.evolution.config",
    "PRESETS": "hexsitl.evolution.config",
    "IndividualTask": "hexsitl.evolution.task",
    "IndividualOutcome": "hexsitl.evolution.task",
    "TaskKind": "hexsitl.evolution.task",
    "RunStore": "hexsitl.evolution.store",
    "Progress": "hexsitl.evolution.runner",
    "evolve": "hexsitl.evolution.runner",
    "resume": "hexsitl.evolution.runner",
    "start_run": "hexsitl.evolution.runner",
    "summarise": "hexsitl.evolution.results",
    "export_best": "hexsitl.evolution.results",
    "mutate": "hexsitl.evolution.operators",
    "tournament": "hexsitl.evolution.operators",
    "truncation": "hexsitl.evolution.operators",
    "repair": "hexsitl.evolution.repair",
}

__all__ = sorted(_LAZY)


__getattr__ = lazy_getattr("hexsitl.evolution", _LAZY, globals())
