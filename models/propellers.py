"""Propeller and motor constants (the paper's public code table), with units and sources."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Propeller:
    """One propeller/motor combination.

    Attributes:
        name: table key, e.g. "5in".
        diameter: propeller diameter H (m); motor boxes are H x H x 2H.
        k_f: thrust coefficient, thrust = k_f omega^2 (N / (rad/s)^2).
        k_m: reaction-torque coefficient, torque = k_m omega^2 (N m / (rad/s)^2).
        omega_max: maximum rotor speed (rad/s); normalised thrust U = (omega / omega_max)^2.
        motor_mass: motor plus propeller mass (kg), a point mass at the arm tip.
    """

    name: str
    diameter: float
    k_f: float
    k_m: float
    omega_max: float
    motor_mass: float

    @property
    def max_thrust(self) -> float:
        """Thrust at full command, k_f omega_max^2 (N)."""
        return self.k_f * self.omega_max**2

    @property
    def max_torque(self) -> float:
        """Reaction torque at full command, k_m omega_max^2 (N m)."""
        return self.k_m * self.omega_max**2


INCH = 0.0254

#: Source: the paper's public code (docs/conventions.md, "Propeller and motor").
PROPELLERS: dict[str, Propeller] = {
    "4in": Propeller("4in", 4 * INCH, 7.24e-7, 8.20e-9, 3927.0, 0.018),
    "5in": Propeller("5in", 5 * INCH, 1.08e-6, 1.22e-8, 3142.0, 0.0196),
    "6in": Propeller("6in", 6 * INCH, 2.21e-6, 2.74e-8, 2618.0, 0.0252),
}

DEFAULT_PROPELLER = "5in"


def get_propeller(name: str) -> Propeller:
    """Look a propeller up by table key ("4in", "5in", "6in"); KeyError lists the choices."""
    try:
        return PROPELLERS[name]
    except KeyError:
        raise KeyError(f"unknown propeller {name!r}; choose one of {sorted(PROPELLERS)}") from None
