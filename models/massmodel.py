"""Mass, centre of gravity and inertia tensor of a body from its geometry (pure functions).

Two inertia models share everything but one term (docs/physics.md, "Two inertia models"):

- "full": each arm rod adds its whole centroidal tensor m L^2 / 12 (I - e e^T), products of
  inertia included. Physically right; realistic physics uses it.
- "paper": the paper's public simulator. A rod adds only the diagonal of that centroidal tensor
  (its products of inertia are dropped; the rod's parallel-axis term is kept whole, as are the
  core's and the motors'). Paper physics uses it. (The public code's clean-ups afterwards --
  entries below 1e-12 set to zero, symmetrisation, a lift for non-positive eigenvalues -- touch
  only round-off on these bodies and are not repeated.) The two agree when the dropped rod
  products cancel over the arms (the standard hexacopter: up to round-off) and differ on
  asymmetric bodies.
"""

from __future__ import annotations

import numpy as np

#: core (flight controller, battery, frame centre) mass (kg)
CORE_MASS = 0.25
#: core box size along body x, y, z (m): 105 x 36 x 35 mm
CORE_SIZE = (0.105, 0.036, 0.035)
#: arm beam mass per metre (kg/m): carbon 1500 kg/m^3 * 5 mm * 10 mm
BEAM_DENSITY = 0.075
#: diagonal inertia floor of the paper's public code (kg m^2); reference-compatibility only
PAPER_INERTIA_FLOOR = 0.01
#: inertia models (see the module docstring)
INERTIA_MODELS = ("full", "paper")


def mass_properties(positions: np.ndarray, motor_mass: float,
                    core_mass: float = CORE_MASS, core_size=CORE_SIZE,
                    beam_density: float = BEAM_DENSITY, inertia_model: str = "full"):
    """Mass, CG and inertia about the CG of core box + rod arms + point motors.

    Args:
        positions: (n, 3) motor positions in the body frame (FRD, m), relative to the core centre;
            each arm is a thin rod from the core centre to its motor.
        motor_mass: mass of one motor with propeller (kg).
        inertia_model: "full" (each rod's whole tensor) or "paper" (the public code's: each
            rod's own tensor reduced to its diagonal). Mass and CG do not depend on it, nor
            does any diagonal entry (bit for bit).
    Returns:
        (mass kg, cg (3,) m, inertia (3, 3) kg m^2 about the CG in body axes).
    """
    if inertia_model not in INERTIA_MODELS:
        raise ValueError(f"inertia_model must be one of {INERTIA_MODELS}, got {inertia_model!r}")
    mass, cg, full, paper = mass_properties_both(positions, motor_mass, core_mass, core_size, beam_density)
    return mass, cg, (paper if inertia_model == "paper" else full)


def mass_properties_both(positions: np.ndarray, motor_mass: float,
                         core_mass: float = CORE_MASS, core_size=CORE_SIZE, beam_density: float = BEAM_DENSITY):
    """`mass_properties` of both inertia models in one pass: (mass, cg, full inertia, paper inertia).

    Each tensor is accumulated with the same operations in the same order as `mass_properties`
    of its model alone, so the results are bit for bit the same.
    """
    r = np.asarray(positions, dtype=float)
    lengths = np.linalg.norm(r, axis=1)
    beam_mass = beam_density * lengths
    mass = core_mass + r.shape[0] * motor_mass + beam_mass.sum()
    cg = (motor_mass * r.sum(axis=0) + (beam_mass[:, None] * r / 2).sum(axis=0)) / mass

    eye = np.eye(3)
    sx, sy, sz = core_size
    inertia = core_mass / 12.0 * np.diag([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])
    inertia = inertia + core_mass * _parallel(-cg)
    paper = inertia.copy()
    for ri, mb, li in zip(r, beam_mass, lengths):
        point = motor_mass * _parallel(ri - cg)
        inertia += point
        paper += point
        if li > 0:
            e = ri / li
            rod = mb * li**2 / 12.0 * (eye - np.outer(e, e))
            centre = mb * _parallel(ri / 2 - cg)
            inertia += rod + centre
            paper += np.diag(np.diag(rod)) + centre  # the public code keeps only the rod's own moments
    return float(mass), cg, inertia, paper


def _parallel(d: np.ndarray) -> np.ndarray:
    """Inertia of a unit point mass at offset d (3,): |d|^2 I - d d^T."""
    return float(d @ d) * np.eye(3) - np.outer(d, d)


def reference_hover_mass(lengths: np.ndarray) -> float:
    """The simpler mass model the paper's public hover test used: 0.25 + 0.05 n + 0.01 sum l (kg)."""
    lengths = np.asarray(lengths, dtype=float)
    return 0.25 + 0.05 * lengths.size + 0.01 * float(lengths.sum())


def clamp_inertia(inertia: np.ndarray, floor: float = PAPER_INERTIA_FLOOR) -> np.ndarray:
    """The public code's clamp: each diagonal term raised to at least `floor` (kg m^2)."""
    out = np.array(inertia, dtype=float, copy=True)
    idx = np.diag_indices(3)
    out[idx] = np.maximum(out[idx], floor)
    return out
