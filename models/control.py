"""Model-based position controller: hover allocation plus discrete LQR with a position-hold loop.

Built once per body: the hover equilibrium (`hexsitl.models.hover.hover(airframe, "free")`, which
may be tilted for an unconventional body) is linearised in the CasADi model
(`hexsitl.models.lqr.hover_linearisation`) and a discrete LQR gain K is solved on the error
state. At run time the controller is stateless: for each body state it forms the error state in
the frame of the reference yaw (the hover attitude composed with the commanded yaw), saturates
the position and yaw errors so that large setpoint steps stay in the linear region, and returns
s = s* - K z clipped to [0, 1], as motor commands U = s^2 (s = sqrt(U) is the normalised
commanded rotor speed, see `hexsitl.models.lqr`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from hexsitl.errors import ConfigError, HoverError
from hexsitl.models.airframe import Airframe
from hexsitl.models.dynamics import Physics, PhysicsConfig, state_size
from hexsitl.models.lqr import (
    HoverLinearisation,
    discrete_lqr,
    held_error_peaks,
    hover_linearisation,
    quat_conj,
    quat_mul,
    quat_yaw,
    wrap_angle,
    yaw_quat,
)


@dataclass(frozen=True)
class ControllerWeights:
    """LQR weights (Bryson's rule: Q_ii = 1 / scale_i^2, R_jj = 1 / command_scale^2) and limits.

    Attributes:
        position_scale: acceptable position error (m).
        velocity_scale: acceptable speed (m/s).
        attitude_scale: acceptable roll/pitch error (rad).
        yaw_scale: acceptable yaw error (rad).
        rate_scale: acceptable body rate (rad/s).
        motor_scale: acceptable rotor speed error as a fraction of omega_max (realistic only).
        command_scale: acceptable change per motor of the LQR input s = sqrt(U).
        max_position_error: the position error is clipped to this norm (m) ...
        max_speed: ... or less, so that the linear closed loop with the error held at the clip
            stays below this speed (m/s) ...
        max_tilt: ... and below this tilt from the hover attitude (rad).
        max_yaw_error: the yaw error is clipped to this (rad).
        analysis_horizon: how long the held-error response is simulated to find its peaks (s).
    """

    position_scale: float = 0.5
    velocity_scale: float = 1.0
    attitude_scale: float = 0.3
    yaw_scale: float = 0.5
    rate_scale: float = 3.0
    motor_scale: float = 1.0
    command_scale: float = 0.3
    max_position_error: float = 1.0
    max_speed: float = 2.0
    max_tilt: float = 0.5
    max_yaw_error: float = 0.5
    analysis_horizon: float = 4.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"ControllerWeights.{f.name} must be a positive number, got {value!r}")

    def cost_matrices(self, physics: Physics, n_rotors: int, omega_max: float):
        """(Q (nz, nz), R (n, n)) on the error state of `hexsitl.models.lqr`."""
        att = [self.attitude_scale, self.attitude_scale, self.yaw_scale]
        scales = [self.position_scale] * 3 + [self.velocity_scale] * 3 + att + [self.rate_scale] * 3
        if Physics.parse(physics) is Physics.REALISTIC:
            scales += [self.motor_scale * omega_max] * n_rotors
        Q = np.diag(1.0 / np.square(scales))
        R = np.eye(n_rotors) / self.command_scale**2
        return Q, R

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class PositionController:
    """Holds a body at a position setpoint (NED, m) and a yaw setpoint, from its hover attitude.

    Args:
        airframe: the body; it must be hover-feasible.
        config: the physics the controller is designed for (and should be simulated with).
        hover_result: a `hexsitl.models.hover.HoverResult` (anything with feasible, u (n,),
            attitude (4,)); default: `hover(airframe, "free")`.
        weights: LQR weights and saturation limits.
    Attributes:
        linearisation: the `HoverLinearisation` (A, B, Ad, Bd on the error state).
        K: (n, nz) LQR gain. P: (nz, nz) Riccati solution.
        error_radius: the position-error clip actually used (m), from the weights' limits.
        peak_speed_per_m, peak_tilt_per_m: held-error response peaks of the linear closed loop.
    Raises:
        HoverError: the body cannot hover, or cannot be stabilised at hover.
    """

    def __init__(self, airframe: Airframe, config: PhysicsConfig | None = None, hover_result=None,
                 *, weights: ControllerWeights | None = None):
        self.airframe = airframe
        self.config = config if config is not None else PhysicsConfig()
        self.weights = weights if weights is not None else ControllerWeights()
        if hover_result is None:
            from hexsitl.models.hover import hover

            hover_result = hover(airframe, "free")
        if not bool(hover_result.feasible):
            raise HoverError(f"{airframe.name}: the body cannot hover (no zero-moment command lifts "
                             f"its weight of {airframe.weight:.3f} N), so it cannot hold a position")
        self.hover_result = hover_result
        physics = self.config.physics
        self.physics = physics
        self.n = airframe.n_rotors
        self.nx = state_size(physics, self.n)
        lin = hover_linearisation(airframe, self.config, hover_result.u, hover_result.attitude)
        self.linearisation: HoverLinearisation = lin
        Q, R = self.weights.cost_matrices(physics, self.n, airframe.propeller.omega_max)
        self.K, self.P = discrete_lqr(lin.Ad, lin.Bd, Q, R)
        w = self.weights
        self.peak_speed_per_m, self.peak_tilt_per_m = held_error_peaks(lin, self.K, w.analysis_horizon)
        self.error_radius = min(w.max_position_error, w.max_speed / self.peak_speed_per_m,
                                w.max_tilt / self.peak_tilt_per_m)

    # ---- error state ------------------------------------------------------------------------
    def body_yaw(self, states: np.ndarray) -> np.ndarray:
        """Yaw (N,) rad of each body relative to its hover attitude (0 at the hover attitude)."""
        lin = self.linearisation
        if self.physics is Physics.PAPER:
            return wrap_angle(states[:, 8] - lin.euler_hover[2])
        return quat_yaw(quat_mul(states[:, 6:10], quat_conj(lin.q_hover)))

    def error_state(self, states, setpoints, yaw_setpoints=None) -> np.ndarray:
        """Saturated error states z (N, nz) of states (N, nx) w.r.t. setpoints (N, 3) NED m, yaw (N,) rad."""
        states, setpoints, yaw_sp = self._check(states, setpoints, yaw_setpoints)
        lin, w = self.linearisation, self.weights
        yaw_now = self.body_yaw(states)
        yaw_ref = yaw_now + np.clip(wrap_angle(yaw_sp - yaw_now), -w.max_yaw_error, w.max_yaw_error)
        c, s = np.cos(yaw_ref), np.sin(yaw_ref)

        def to_ref_frame(v):  # Rz(-yaw_ref) v, (N, 3)
            return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)

        e_pos = to_ref_frame(states[:, 0:3] - setpoints)
        norm = np.linalg.norm(e_pos, axis=1, keepdims=True)
        e_pos = e_pos * np.minimum(1.0, self.error_radius / np.maximum(norm, 1e-300))
        z = np.empty((states.shape[0], lin.nz))
        z[:, 0:3] = e_pos
        z[:, 3:6] = to_ref_frame(states[:, 3:6])
        if self.physics is Physics.PAPER:
            z[:, 6:8] = states[:, 6:8] - lin.euler_hover[0:2]
            z[:, 8] = wrap_angle(states[:, 8] - lin.euler_hover[2] - yaw_ref)
            z[:, 9:12] = states[:, 9:12]
        else:
            q_ref = quat_mul(yaw_quat(yaw_ref), lin.q_hover)
            q_err = quat_mul(quat_conj(q_ref), states[:, 6:10])
            q_err *= np.where(q_err[:, :1] < 0, -1.0, 1.0)
            z[:, 6:9] = 2.0 * q_err[:, 1:4]
            z[:, 9:12] = states[:, 10:13]
            z[:, 12:] = states[:, 13:] - lin.x_star[13:]
        return z

    # ---- commands ---------------------------------------------------------------------------
    def command_batch(self, states, setpoints, yaw_setpoints=None) -> np.ndarray:
        """Motor commands U (N, n) in [0, 1].

        Args:
            states: (N, nx) body states of this controller's physics.
            setpoints: (N, 3) or (3,) position setpoints, NED m.
            yaw_setpoints: (N,), scalar or None (0: the hover attitude's heading), rad.
        """
        z = self.error_state(states, setpoints, yaw_setpoints)
        v = np.clip(self.linearisation.v_star - z @ self.K.T, 0.0, 1.0)
        return v * v

    def command(self, state, position_setpoint, yaw_setpoint: float | None = None) -> np.ndarray:
        """Motor commands U (n,) in [0, 1] for one state (nx,) and a setpoint (3,) NED m."""
        state = np.asarray(state, dtype=float)
        if state.shape != (self.nx,):
            raise ConfigError(f"state must have shape ({self.nx},) for {self.physics.value} physics "
                              f"with {self.n} rotors, got {state.shape}")
        yaw = None if yaw_setpoint is None else np.array([float(yaw_setpoint)])
        return self.command_batch(state[None], np.asarray(position_setpoint, dtype=float).reshape(1, 3), yaw)[0]

    def hover_state(self, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
        """The equilibrium state (nx,) at `position` (NED m) and relative `yaw` (rad), rotors at omega*."""
        lin = self.linearisation
        x = lin.x_star.copy()
        x[0:3] = position
        if self.physics is Physics.PAPER:
            x[8] = wrap_angle(lin.euler_hover[2] + yaw)
        else:
            x[6:10] = quat_mul(yaw_quat(yaw), lin.q_hover)
        return x

    def _check(self, states, setpoints, yaw_setpoints):
        states = np.asarray(states, dtype=float)
        if states.ndim != 2 or states.shape[1] != self.nx:
            raise ConfigError(f"states must have shape (N, {self.nx}) for {self.physics.value} physics "
                              f"with {self.n} rotors, got {states.shape}")
        N = states.shape[0]
        setpoints = np.asarray(setpoints, dtype=float)
        if setpoints.shape == (3,):
            setpoints = np.broadcast_to(setpoints, (N, 3))
        if setpoints.shape != (N, 3):
            raise ConfigError(f"setpoints must have shape ({N}, 3) or (3,), got {setpoints.shape}")
        yaw = np.zeros(N) if yaw_setpoints is None else np.asarray(yaw_setpoints, dtype=float)
        if yaw.ndim == 0:
            yaw = np.full(N, float(yaw))
        if yaw.shape != (N,):
            raise ConfigError(f"yaw_setpoints must have shape ({N},) or be a scalar, got {yaw.shape}")
        return states, setpoints, yaw
