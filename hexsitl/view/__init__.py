"""3-D views of flights in the browser (viser): a self-contained HTML replay and a live view.

Modules: flight (`ViewFlight`: what is drawn, from states, a ULog or the SITL's JSON log), scene
(gates, bounds, the body from its genome, trails), replay (`write_replay`, `read_replay`),
evaluation (`write_evaluation_replay`, `evaluation_flight`: an evaluation's own flight), sources (what `hexsitl view`
replays; `replay_run` for `evaluate --html` and the demo), live (`LiveView`).
viser loads only when a view is built (`hexsitl.view.deps`); importing this package costs nothing.
"""

from __future__ import annotations

from hexsitl.lazy import lazy_getattr

_LAZY = {
    "ViewFlight": "hexsitl.view.flight:ViewFlight",
    "write_replay": "hexsitl.view.replay:write_replay",
    "read_replay": "hexsitl.view.replay:read_replay",
    "evaluation_flight": "hexsitl.view.evaluation:evaluation_flight",
    "write_evaluation_replay": "hexsitl.view.evaluation:write_evaluation_replay",
    "LiveView": "hexsitl.view.live:LiveView",
    "replay_run": "hexsitl.view.sources:replay_run",
}

__all__ = sorted(_LAZY)
__getattr__ = lazy_getattr(__name__, _LAZY, globals())
