"""Closed-loop flights of one body under the model-based controller (setpoint steps, for demos and checks)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexsitl.models.dynamics import PhysicsConfig


@dataclass(frozen=True)
class SetpointFlight:
    """A flight through a list of position setpoints.

    times (T,) s; positions (T, 3) NED m; setpoints (T, 3); final_error m (distance to the last
    setpoint at the end); settle_time s (last time the error to the current setpoint exceeded 5 cm
    after the final setpoint change, measured from that change; None if it never settled).
    """

    times: np.ndarray
    positions: np.ndarray
    setpoints: np.ndarray
    final_error: float
    settle_time: float | None


def fly_setpoints(airframe, setpoints, seconds_each: float = 4.0,
                  config: PhysicsConfig = PhysicsConfig(), start=(0.0, 0.0, -1.0)) -> SetpointFlight:
    """Hover at `start`, then hold each setpoint (K, 3) for `seconds_each` under the LQR controller."""
    from hexsitl.models.control import PositionController
    from hexsitl.simulator import Simulator

    ctrl = PositionController(airframe, config)
    sim = Simulator([airframe], config)
    x = ctrl.hover_state(np.asarray(start, float))[None, :]
    steps = int(round(seconds_each / config.dt))
    times, pos, sps = [], [], []
    t = 0.0
    for sp in np.asarray(setpoints, float):
        for _ in range(steps):
            u = ctrl.command(x[0], sp)
            x = sim.step(x, u[None, :])
            t += config.dt
            times.append(t)
            pos.append(x[0, 0:3].copy())
            sps.append(sp)
    times, pos, sps = np.array(times), np.array(pos), np.array(sps)
    err = np.linalg.norm(pos - sps, axis=1)
    last = len(setpoints) - 1
    seg = slice(last * steps, None)
    above = np.flatnonzero(err[seg] > 0.05)
    settle = (None if above.size and above[-1] == steps - 1
              else (0.0 if not above.size else float((above[-1] + 1) * config.dt)))
    return SetpointFlight(times, pos, sps, float(err[-1]), settle)
