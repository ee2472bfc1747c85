"""The body's step over one shooting interval of free duration, composed from hexsitl's one CasADi model.

`interval_step(physics, n, substeps)` is `models.dynamics.discrete_step` with the step length as
an input: the same continuous dynamics (`continuous_dynamics`), the same integrator (explicit
Euler for paper physics, RK4 with the quaternion renormalised after each substep for
realistic), so with h = dt and substeps equal it is the simulator's step. The solver's command
variable is `v`: the command U itself in paper physics (thrust is linear in U there) and
s = sqrt(U), the normalised commanded rotor speed, in realistic physics (omega_c = omega_max
sqrt(U) has an infinite slope at U = 0; in s it is linear). `to_command` maps v to U.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np

from hexsitl.models.dynamics import (
    ParamLayout,
    Physics,
    PhysicsConfig,
    continuous_dynamics,
    discrete_step,
    integrate,
    state_size,
)


def to_command(physics, v):
    """Commands U (same shape) of solver command variables v: U = v (paper) or v^2 (realistic)."""
    return v if Physics.parse(physics) is Physics.PAPER else v * v


def from_command(physics, u):
    """Solver command variables v of commands U in [0, 1] (numpy)."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u if Physics.parse(physics) is Physics.PAPER else np.sqrt(u)


@cache
def interval_step(physics, n_rotors: int, substeps: int) -> ca.Function:
    """F(x (nx,), v (n,), p (6 n + 24,), h (1,)) -> state after h seconds with the command held.

    `substeps` integrator steps of h / substeps each, integrator as in `PhysicsConfig`.
    """
    physics = Physics.parse(physics)
    f = continuous_dynamics(physics, n_rotors)
    integrator = PhysicsConfig(physics).integrator
    x = ca.SX.sym("x", state_size(physics, n_rotors))
    v = ca.SX.sym("v", n_rotors)
    p = ca.SX.sym("p", ParamLayout(n_rotors).size)
    h_total = ca.SX.sym("h")
    xk = integrate(f, x, to_command(physics, v), p, h_total / substeps, int(substeps), integrator)
    return ca.Function(f"hexsitl_opt_{physics.value}_interval{n_rotors}_{substeps}", [x, v, p, h_total], [xk],
                       ["x", "v", "p", "h"], ["x_next"])


@cache
def grid_step(config: PhysicsConfig, n_rotors: int) -> ca.Function:
    """G(x, v, p) -> x_next: the simulator's own discrete step (`discrete_step(config, n)`) fed U(v)."""
    step = discrete_step(config, n_rotors)
    x = ca.SX.sym("x", state_size(config.physics, n_rotors))
    v = ca.SX.sym("v", n_rotors)
    p = ca.SX.sym("p", ParamLayout(n_rotors).size)
    return ca.Function(f"hexsitl_opt_{config.physics.value}_grid{n_rotors}", [x, v, p],
                       [step(x, to_command(config.physics, v), p)], ["x", "v", "p"], ["x_next"])
