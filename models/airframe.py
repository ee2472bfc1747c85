"""The Airframe: an arbitrary-geometry multirotor body built from its genome, with derived physics."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexsitl.models.collision import overlapping_pairs
from hexsitl.models.genome import normalise_genome, standard_genome
from hexsitl.models.massmodel import (
    CORE_MASS,
    INERTIA_MODELS,
    clamp_inertia,
    mass_properties_both,
    reference_hover_mass,
)
from hexsitl.models.propellers import DEFAULT_PROPELLER, Propeller, get_propeller

GRAVITY = 9.81  # m/s^2


def motor_geometry(genome: np.ndarray):
    """Motor positions (n, 3), thrust axes (n, 3) and spin signs (n,) in the body frame (FRD).

    r = l (cos th_a cos psi_a, cos th_a sin psi_a, sin th_a);
    d = (sin th_m cos psi_m, sin th_m sin psi_m, -cos th_m) (th_m = 0 thrusts up, -z);
    s = +1 clockwise (dir = 1), -1 counter-clockwise.
    """
    l, psa, tha, psm, thm, direction = (genome[:, k] for k in range(6))
    r = l[:, None] * np.stack([np.cos(tha) * np.cos(psa), np.cos(tha) * np.sin(psa), np.sin(tha)], 1)
    d = np.stack([np.sin(thm) * np.cos(psm), np.sin(thm) * np.sin(psm), -np.cos(thm)], 1)
    s = np.where(direction > 0.5, 1.0, -1.0)
    return r, d, s


def allocation_matrix(positions, axes, spin, origin, propeller: Propeller) -> np.ndarray:
    """Effectiveness matrix (6, n): force rows then moment rows about `origin`, per unit of U.

    Column i: Bf_i = k_f w_max^2 d_i, Bm_i = (r_i - origin) x Bf_i + k_m w_max^2 s_i d_i,
    with U_i = (omega_i / omega_max)^2 the normalised thrust.
    """
    bf = propeller.max_thrust * axes
    bm = np.cross(positions - origin, bf) + propeller.max_torque * spin[:, None] * axes
    return np.vstack([bf.T, bm.T])


@dataclass(frozen=True, eq=False)
class Airframe:
    """A multirotor body. Build with `from_genome`, `standard` or `load`.

    Attributes (all SI, body frame FRD):
        genome: (n, 6) canonical genome (angles in [-pi, pi), dir in {0, 1}).
        propeller: the propeller/motor of every arm.
        name: a label.
        motor_positions: (n, 3) m, relative to the core centre (geometry origin).
        motor_axes: (n, 3) unit thrust directions.
        spin: (n,) +1 clockwise, -1 counter-clockwise.
        mass: kg. cg: (3,) m. inertia: (3, 3) kg m^2 about the CG (full tensor, no clamp).
        paper_inertia: (3, 3) kg m^2, the paper's public inertia model (each rod's own products
            of inertia dropped; no clamp); what paper physics uses.
        allocation: (6, n) force then moment rows about the CG per unit of normalised thrust U.
        collisions: pairs of motors whose boxes overlap (the paper's repair rule).
    """

    genome: np.ndarray
    propeller: Propeller
    name: str = "custom"
    motor_positions: np.ndarray = field(init=False, repr=False)
    motor_axes: np.ndarray = field(init=False, repr=False)
    spin: np.ndarray = field(init=False, repr=False)
    mass: float = field(init=False)
    cg: np.ndarray = field(init=False, repr=False)
    inertia: np.ndarray = field(init=False, repr=False)
    paper_inertia: np.ndarray = field(init=False, repr=False)
    allocation: np.ndarray = field(init=False, repr=False)
    collisions: tuple = field(init=False, repr=False)

    def __post_init__(self):
        g = normalise_genome(self.genome)
        g.setflags(write=False)
        r, d, s = motor_geometry(g)
        mass, cg, inertia, paper_inertia = mass_properties_both(r, self.propeller.motor_mass)
        alloc = allocation_matrix(r, d, s, cg, self.propeller)
        values = dict(genome=g, motor_positions=r, motor_axes=d, spin=s, mass=mass, cg=cg,
                      inertia=inertia, paper_inertia=paper_inertia, allocation=alloc)
        for key, value in values.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, key, value)
        object.__setattr__(self, "collisions", tuple(overlapping_pairs(r, self.propeller.diameter)))

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def from_genome(cls, genome, propeller: str | Propeller = DEFAULT_PROPELLER,
                    name: str = "custom") -> Airframe:
        """Build from a genome (n, 6); angles wrap into [-pi, pi), dir > 0.5 means clockwise.

        Raises AirframeError only for a wrong shape, non-finite values or an arm length
        outside [0.09, 0.4] m. Colliding motors are allowed here (see `collisions`).
        """
        prop = get_propeller(propeller) if isinstance(propeller, str) else propeller
        return cls(genome=genome, propeller=prop, name=name)

    @classmethod
    def standard(cls, n_arms: int = 6, propeller: str = DEFAULT_PROPELLER) -> Airframe:
        """The conventional multirotor with n equal arms (hexacopter for n = 6)."""
        return cls.from_genome(standard_genome(n_arms), propeller,
                               name="hexacopter" if n_arms == 6 else f"standard{n_arms}")

    @classmethod
    def load(cls, name_or_path, allow_collisions: bool | None = None) -> Airframe:
        """Load a bundled airframe by name ("hexacopter", "quadcopter", "tilted") or a TOML path."""
        from hexsitl.models.airframe_io import load_airframe

        return load_airframe(name_or_path, allow_collisions=allow_collisions)

    def save(self, path) -> Path:
        """Write this airframe as a TOML file (exact round trip through `load`)."""
        from hexsitl.models.airframe_io import save_airframe

        return save_airframe(self, path)

    # ---- derived views ------------------------------------------------------------------
    @property
    def n_rotors(self) -> int:
        """Number of arms/rotors n."""
        return int(self.genome.shape[0])

    @property
    def weight(self) -> float:
        """m g (N)."""
        return self.mass * GRAVITY

    def inertia_for(self, clamp: bool, model: str = "full") -> np.ndarray:
        """Inertia (3, 3) of inertia model `model` ("full" or "paper"); with `clamp`, the public
        code's 0.01 kg m^2 diagonal floor applied. A physics setting's own choice of both is
        `models.dynamics.body_inertia(airframe, config)`."""
        if model not in INERTIA_MODELS:
            raise ValueError(f"inertia model must be one of {INERTIA_MODELS}, got {model!r}")
        base = self.paper_inertia if model == "paper" else self.inertia
        return clamp_inertia(base) if clamp else np.array(base)

    def reference_hover_model(self):
        """(mass, allocation about the geometry origin) of the paper's public hover test."""
        mass = reference_hover_mass(self.genome[:, 0])
        alloc = allocation_matrix(self.motor_positions, self.motor_axes, self.spin,
                                  np.zeros(3), self.propeller)
        return mass, alloc

    def to_dict(self) -> dict:
        """JSON-friendly description: genome plus derived geometry and mass properties."""
        return {
            "name": self.name,
            "propeller": self.propeller.name,
            "genome": self.genome.tolist(),
            "motor_positions": self.motor_positions.tolist(),
            "motor_axes": self.motor_axes.tolist(),
            "spin": self.spin.tolist(),
            "mass": self.mass,
            "cg": self.cg.tolist(),
            "inertia": self.inertia.tolist(),
            "allocation": self.allocation.tolist(),
            "collisions": [list(p) for p in self.collisions],
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    def same_body(self, other: Airframe) -> bool:
        """True when genome and propeller are identical (names may differ)."""
        return self.propeller == other.propeller and np.array_equal(self.genome, other.genome)

    def __eq__(self, other):
        return isinstance(other, Airframe) and self.same_body(other) and self.name == other.name

    def __hash__(self):
        return hash((self.name, self.propeller, self.genome.tobytes()))


__all__ = ["Airframe", "GRAVITY", "CORE_MASS", "allocation_matrix", "motor_geometry"]
