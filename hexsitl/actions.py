"""The action mapping: a policy's actions in [-1, 1] -> motor commands U in [0, 1], defined once.

U_i = clip((a_i + OFFSET) * SCALE, 0, 1), i.e. clip((a + 1) / 2, 0, 1). U_i is the normalised
thrust (omega_i / omega_max)^2 of rotor i, in arm order. Every Python path that turns actions
into commands calls `actions_to_commands`; the ONNX graph and the C header are built from
OFFSET and SCALE; the compiled env core (hexsitl/csrc/env_core.c) has its own copy, which
tests/test_actions.py checks against this one.
"""

from __future__ import annotations

import numpy as np

#: the range of a policy's actions (SB3's Box action space)
ACTION_RANGE = (-1.0, 1.0)
#: the range of the motor commands U
COMMAND_RANGE = (0.0, 1.0)
#: U = clip((a + OFFSET) * SCALE, *COMMAND_RANGE)
OFFSET = 1.0
SCALE = 0.5
#: the mapping in words, as exported policies describe it
MAPPING = (f"clip((a + {OFFSET:g}) / {1 / SCALE:g}, {COMMAND_RANGE[0]:g}, {COMMAND_RANGE[1]:g}) "
           "of the deterministic policy action a")


def actions_to_commands(actions) -> np.ndarray:
    """Motor commands of policy actions.

    Args:
        actions: (..., n) actions, nominally in [-1, 1]; values outside are clipped by the
            mapping's own clip to [0, 1].
    Returns:
        (..., n) commands U in [0, 1] (normalised thrust per rotor). A floating-point input
        keeps its dtype (a float32 policy output is mapped in float32, as the ONNX graph
        maps it); anything else becomes float64.
    """
    a = np.asarray(actions)
    if not np.issubdtype(a.dtype, np.floating):
        a = a.astype(np.float64)
    lo, hi = COMMAND_RANGE
    return np.clip((a + a.dtype.type(OFFSET)) * a.dtype.type(SCALE), a.dtype.type(lo), a.dtype.type(hi))


def commands_to_actions(commands) -> np.ndarray:
    """The inverse of `actions_to_commands` on [0, 1]: a = U / SCALE - OFFSET.

    Args:
        commands: (..., n) motor commands U in [0, 1] (a controller that outputs commands, e.g.
            an ONNX policy, driving an env that takes actions).
    Returns:
        (..., n) float64 actions in [-1, 1] for commands in [0, 1].
    """
    return np.asarray(commands, dtype=float) / SCALE - OFFSET
