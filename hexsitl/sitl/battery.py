"""A simple simulated LiPo battery for telemetry: charge drawn by the motors, voltage from charge.

Current: I = I_idle + I_motor_max * sum_i U_i^1.5 (rotor power grows as thrust^1.5 and U is the
normalised thrust), charge Q(t) = Q0 - integral I dt. Open-circuit cell voltage is linear in the
state of charge between v_empty and v_full; the pack sags by I * R_internal. It does not feed back
into the flight physics (the motors keep their full speed range).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hexsitl.errors import ConfigError


@dataclass(frozen=True)
class BatteryConfig:
    """cells: series cells; capacity_mah: mAh; v_full, v_empty: V per cell;
    idle_current, motor_max_current: A (the latter per motor at U = 1); resistance: ohm (pack)."""

    cells: int = 4
    capacity_mah: float = 1500.0
    v_full: float = 4.2
    v_empty: float = 3.5
    idle_current: float = 0.3
    motor_max_current: float = 25.0
    resistance: float = 0.02

    def __post_init__(self):
        if not (int(self.cells) == self.cells and 1 <= self.cells <= 10):
            raise ConfigError(f"battery cells must be an integer in [1, 10], got {self.cells!r}")
        for name in ("capacity_mah", "v_full", "v_empty", "idle_current", "motor_max_current"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"battery {name} must be a positive number, got {value!r}")
        if not self.v_empty < self.v_full:
            raise ConfigError("battery v_empty must be below v_full")


@dataclass(frozen=True)
class BatteryState:
    """voltage: V (pack); current: A; consumed_mah: mAh; remaining: fraction in [0, 1];
    cell_voltage: V; time_remaining: s at the present current."""

    voltage: float
    current: float
    consumed_mah: float
    remaining: float
    cell_voltage: float
    time_remaining: float


class Battery:
    """Integrates the charge drawn by motor commands; `state` reports the present values."""

    def __init__(self, config: BatteryConfig | None = None):
        self.config = config if config is not None else BatteryConfig()
        self.consumed_mah = 0.0
        self.current = self.config.idle_current

    def reset(self) -> None:
        self.consumed_mah, self.current = 0.0, self.config.idle_current

    def update(self, commands, dt: float, armed: bool) -> None:
        """Draw current for dt seconds with motor commands (n,) in [0, 1]."""
        c = self.config
        u = np.clip(np.nan_to_num(np.asarray(commands, dtype=float)), 0.0, 1.0)
        self.current = c.idle_current + (c.motor_max_current * float(np.sum(u**1.5)) if armed else 0.0)
        self.consumed_mah = min(c.capacity_mah, self.consumed_mah + self.current * dt / 3.6)

    @property
    def state(self) -> BatteryState:
        c = self.config
        soc = max(0.0, 1.0 - self.consumed_mah / c.capacity_mah)
        cell = c.v_empty + (c.v_full - c.v_empty) * soc
        volts = max(0.0, c.cells * cell - self.current * c.resistance)
        left = (c.capacity_mah - self.consumed_mah) * 3.6 / self.current if self.current > 0 else math.inf
        return BatteryState(voltage=volts, current=self.current, consumed_mah=self.consumed_mah,
                            remaining=soc, cell_voltage=volts / c.cells, time_remaining=left)
