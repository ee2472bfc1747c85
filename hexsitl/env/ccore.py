"""Batched racing-env core in compiled C: the same envs as NumpyRaceCore, one C call per step.

`CompiledRaceCore` has the interface and the semantics of `hexsitl.env.core.NumpyRaceCore`.
Each `step` is one call into hexsitl/csrc/env_core.c, which maps actions to commands, runs the
physics batch generated from the CasADi model (`hexsitl.cbuild.codegen`, the same library the
Simulator steps with: `Simulator.kernel`, its packed parameters included), then, per env (blocks
of envs shared by the threads of hexsitl/csrc/pool.c), gate passing, laps, reward, termination,
terminal observation, auto-reset (start states drawn with the counter RNG of
`hexsitl.env.rng`, as `hexsitl.env.starts` does) and the observation. Python only slices the
envs that ended. With the same seed and actions the states, rewards, flags and episode results
equal the numpy core's bit for bit; realistic-physics observations may differ by a few units in
the last place of the Euler angles (the C core's vectorised atan2/asin vs numpy's).

Importing this module raises ImportError when no C compiler is available (or
HEXSITL_NO_COMPILER is set), so `hexsitl.env.factory.make_core` falls back to numpy. The struct
the C step reads, its ctypes mirror and the check of one against the other are
`hexsitl.env.cstruct`.
"""

from __future__ import annotations

import ctypes
import hashlib
from functools import cache
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hexsitl import cbuild
from hexsitl.env import core, starts
from hexsitl.env.config import CrashReason, EnvConfig
from hexsitl.env.core import StepOut, batch_bodies, body_hover_starts
from hexsitl.env.cstruct import ENTRIES, Env, check_layout, read_csrc
from hexsitl.errors import ConfigError, SimulationError
from hexsitl.models.dynamics import Physics
from hexsitl.observation import OBS_SIZE, gate_observation

if TYPE_CHECKING:
    from _ctypes import CFuncPtr

if cbuild.find_compiler() is None:
    raise ImportError("the compiled env core needs a C compiler (none found or HEXSITL_NO_COMPILER set)")

_P = ctypes.c_void_p
_D3 = ctypes.c_double * 3
#: no fused multiply-adds, and no SLP vectorisation (GCC 12 forms fused multiply-add/subtract
#: from quaternion products there even with -ffp-contract=off): numpy's rounding, op by op
_FLAGS = ("-ffp-contract=off", "-fno-tree-slp-vectorize")


#: the files of the env library (hexsitl/csrc), compiled as one unit: env_core.c
_SOURCES = ("env_core.c", "env_math.h", "env_fields.h", "pool.c")
#: the struct's entries and ctypes mirror the library is checked against and described with
#: (read here at each call, so a test can swap them)
_ENTRIES, _Env = ENTRIES, Env


class _Library(NamedTuple):
    step: CFuncPtr
    reset: CFuncPtr
    observe: CFuncPtr
    euler: CFuncPtr
    block: int  # envs per block of a step (HXE_BLOCK)


def library_files() -> tuple[dict[str, str], str]:
    """(file name -> text of the env library, its symbol prefix)."""
    texts = {name: read_csrc(name) for name in _SOURCES}
    digest = hashlib.sha256("\0".join(texts[n] for n in _SOURCES).encode()).hexdigest()[:12]
    prefix = f"hexsitl_env_{digest}_"
    texts["env_core.c"] = f"#define HXE_PREFIX {prefix}\n" + texts["env_core.c"]
    return texts, prefix


@cache
def _library() -> _Library:
    """The env library's functions and block size (built once, cached on disk), its struct
    checked against the ctypes mirror field by field."""
    files, prefix = library_files()
    compiler = cbuild.require_compiler()
    lib = cbuild.load_library(cbuild.build("env-core", files, compiler.flags(_FLAGS),
                                           units=("env_core.c",), compiler=compiler))
    constants = check_layout(lib, prefix, _Env, _ENTRIES)
    fns = []
    for name, args, res in (("step", [_P, _P], ctypes.c_long), ("reset", [_P], None),
                            ("observe", [_P, _P], None), ("euler", [_P, _P, ctypes.c_long], None)):
        fn = getattr(lib, prefix + name)
        fn.argtypes, fn.restype = args, res
        fns.append(fn)
    step, reset, observe, euler = fns
    return _Library(step, reset, observe, euler, block=constants["block"])


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (M, 3) rad of unit quaternions q (M, 4) (w, x, y, z), computed by the C
    core's own atan2/asin (as in its observations; within a few ulp of observation.quat_to_euler)."""
    q = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 4)
    out = np.empty((q.shape[0], 3))
    _library().euler(q.ctypes.data, out.ctypes.data, q.shape[0])
    return out


def _unique_rows(items, fn):
    """fn(item) per item, computed once per distinct object: list of results in item order."""
    seen: dict[int, object] = {}
    for a in items:
        if id(a) not in seen:
            seen[id(a)] = fn(a)
    return [seen[id(a)] for a in items]


_INT_STATE = ("episode", "target", "t", "gates", "lap_start", "laps")
_FLOAT_STATE = ("ep_return", "lap_time_sum", "d_prev")


def _state_view(name: str):
    return property(lambda self: self._state[name], doc=f"env state `{name}` (updated in place)")


class CompiledRaceCore:
    """N racing envs stepped in C. Args as NumpyRaceCore: airframes (one or N), track, config,
    n_envs, seed, threads (threads of the C step, hexsitl/csrc/pool.c), simulator (optional
    compiled Simulator whose kernel and packed parameters the core steps with, so its
    `set_airframe` reaches the core too).

    The arrays of `step`'s StepOut over all envs (obs (N, 16), reward, terminated, truncated) are
    buffers of this core, overwritten by the next step or reset: copy them to keep them. The
    per-ended-env arrays (done_idx, terminal_obs, ep_*) are fresh. `reset` returns a fresh array.
    Env state (states (N, nx), target, episode, t, gates, laps, lap_start (N,) int; ep_return,
    lap_time_sum, d_prev (N,) float) are arrays the C code updates in place: write into them
    (core.states[i, 0:3] = ...), they cannot be replaced.
    """

    def __init__(self, airframes, track, config: EnvConfig = EnvConfig(), n_envs: int = 1,
                 seed: int = 0, threads: int = 1, simulator=None):
        self.config, self.track, self.n_envs = config, track, n_envs
        self.airframes, self.sim = batch_bodies(airframes, n_envs, config, threads, simulator)
        if self.sim.n != n_envs or self.sim.config != config.physics:
            raise ConfigError("the simulator does not match the envs (batch size or physics)")
        kernel = self.sim.kernel
        if kernel is None:
            raise SimulationError("the compiled env core needs the compiled simulator")
        self.nx, self.n_act = self.sim.nx, self.sim.nu
        self.obs_size = OBS_SIZE
        self.dt = config.physics.dt
        self.threads = int(threads)
        quats, omegas = zip(*_unique_rows(self.airframes, lambda a: tuple(
            r[0] for r in body_hover_starts([a], config))))
        self.hover_quat = np.ascontiguousarray(quats, dtype=float)
        self.hover_omega = np.ascontiguousarray(omegas, dtype=float).reshape(n_envs, self.n_act)
        lib = _library()
        self._step_fn, self._reset_fn, self._observe_fn = lib.step, lib.reset, lib.observe
        if lib.block % kernel.chunk:
            raise SimulationError(f"physics chunk {kernel.chunk} does not divide the env block {lib.block}")
        self._packed = kernel.packed  # the Simulator's array: it stays alive with self.sim
        self._allocate()
        self._env = self._describe(kernel.address)
        self._env_ref = ctypes.addressof(self._env)
        self.seed = int(seed)
        self.reset(seed)

    @property
    def params(self) -> np.ndarray:
        """(N, 6 n + 24) parameter rows of the bodies (read-only; see Simulator.params)."""
        return self.sim.params

    # ---- buffers ---------------------------------------------------------------------------
    def _allocate(self):
        n, nx, nu = self.n_envs, self.nx, self.n_act
        self._state = {"states": np.zeros((n, nx))}
        self._state.update({k: np.zeros(n, dtype=np.int64) for k in _INT_STATE})
        self._state.update({k: np.zeros(n) for k in _FLOAT_STATE})
        self._commands, self._prev_pos = np.zeros((n, nu)), np.zeros((n, 3))
        self._invalid = np.zeros(n, dtype=np.uint8)
        self._obs, self._terminal_obs = np.zeros((n, OBS_SIZE)), np.zeros((n, OBS_SIZE))
        self._reward = np.zeros(n)
        self._out_float = np.zeros((2, n))  # return, lap time
        self._no_idx, self._no_float = np.zeros(0, np.int64), np.zeros(0)  # when no env ended
        self._no_obs = np.zeros((0, OBS_SIZE))
        for empty in (self._no_idx, self._no_float, self._no_obs):
            empty.setflags(write=False)
        self._flags = np.zeros((3, n), dtype=np.bool_)  # terminated, truncated, done
        self._out_int = np.zeros((4, n), dtype=np.int64)  # length, gates, laps, crash
        tr = self.track
        g = np.ascontiguousarray(tr.gate_positions, dtype=float)
        yaw = np.ascontiguousarray(tr.gate_yaws, dtype=float)
        n_gates = g.shape[0]
        nxt = (np.arange(n_gates) + 1) % n_gates
        has_next = np.ones(n_gates, bool) if tr.loop else np.arange(n_gates) + 1 < n_gates
        zeros = np.zeros((n_gates, 3))
        # observation entries 12-15 per target gate, from the reference function itself
        nxt_obs = gate_observation(zeros, zeros, zeros, zeros, g, yaw, g[nxt], yaw[nxt], has_next)
        self._tables = {"gate_pos": g, "gate_yaw": yaw, "gate_cos": np.cos(yaw),
                        "gate_sin": np.sin(yaw),
                        "gate_normal": np.ascontiguousarray(tr.gate_normals, dtype=float),
                        "gate_half": np.ascontiguousarray(tr.gate_sizes, dtype=float) / 2,
                        "gate_next": np.ascontiguousarray(nxt_obs[:, 12:16])}

    def _describe(self, physics_address: int) -> ctypes.Structure:  # an _Env
        cfg, tr, s = self.config, self.track, self.config.start
        lo, hi = cfg.bounds(tr)
        for name in ("position", "velocity", "attitude", "rates"):
            if len(getattr(s, name)) != 3:
                raise ConfigError(f"start.{name} needs 3 half-widths, got {getattr(s, name)!r}")
        env = _Env(n_envs=self.n_envs, nx=self.nx, nu=self.n_act, n_params=self.params.shape[1],
                   n_gates=tr.gate_positions.shape[0], episode_steps=cfg.episode_steps,
                   paper=cfg.physics.physics is Physics.PAPER, loop=bool(tr.loop),
                   randomise=bool(cfg.randomise), hover_start=bool(cfg.hover_start),
                   threads=self.threads, reason_none=CrashReason.NONE,
                   reason_oob=CrashReason.OUT_OF_BOUNDS, reason_nonfinite=CrashReason.NONFINITE,
                   reason_timeout=CrashReason.TIMEOUT, reason_finished=CrashReason.FINISHED,
                   draw_gate=starts.D_GATE, draw_gate_pick=starts.D_GATE_PICK,
                   draw_pos=starts.D_POS, draw_vel=starts.D_VEL, draw_att=starts.D_ATT,
                   draw_rates=starts.D_RATES,
                   dt=self.dt, crash_reward=cfg.crash_reward, rate_penalty=cfg.rate_penalty,
                   diverged=core.DIVERGED,
                   random_gate=s.random_gate, start_yaw=float(tr.start_yaw),
                   start_offset=float(s.gate_offset),
                   start_pos=_D3(*map(float, tr.start_position)),
                   lo=_D3(*map(float, lo)), hi=_D3(*map(float, hi)),
                   pos_w=_D3(*s.position), vel_w=_D3(*s.velocity), att_w=_D3(*s.attitude),
                   rate_w=_D3(*s.rates), physics=physics_address)
        arrays = dict(self._tables, **self._state, params=self._packed, hover_quat=self.hover_quat,
                      hover_omega=self.hover_omega, commands=self._commands, prev_pos=self._prev_pos,
                      invalid=self._invalid, obs=self._obs, reward=self._reward,
                      terminal_obs=self._terminal_obs, out_return=self._out_float[0],
                      out_lap_time=self._out_float[1], terminated=self._flags[0],
                      truncated=self._flags[1], done=self._flags[2], out_length=self._out_int[0],
                      out_gates=self._out_int[1], out_laps=self._out_int[2],
                      out_crash=self._out_int[3])
        for name, arr in arrays.items():
            if not (arr.flags.c_contiguous and arr.dtype.itemsize in (1, 8)):
                raise SimulationError(f"env buffer {name} is not a contiguous array")
            setattr(env, name, arr.ctypes.data)
        self._keep = arrays  # the struct holds raw pointers: keep the arrays alive
        return env

    # ---- state -----------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset every env (episode counters restart at 0); returns observations (N, 16)."""
        if seed is not None:
            self.seed = int(seed)
        self._env.seed = self.seed & 0xFFFFFFFFFFFFFFFF
        self._reset_fn(self._env_ref)
        return self._obs.copy()

    def observe(self, idx=None) -> np.ndarray:
        """Observations (N, 16) of the current states, or (M, 16) of envs idx."""
        out = np.empty((self.n_envs, OBS_SIZE))
        self._observe_fn(self._env_ref, out.ctypes.data)
        return out if idx is None else out[idx]

    # ---- step ------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepOut:
        """Advance all envs one control step with actions (N, n) in [-1, 1]."""
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != (self.n_envs, self.n_act):
            raise SimulationError(f"actions must have shape ({self.n_envs}, {self.n_act}), "
                                  f"got {a.shape}")
        if self._step_fn(self._env_ref, a.ctypes.data):
            idx = np.flatnonzero(self._flags[2])
            ret, lap_time = self._out_float[:, idx]
            length, gates, laps, crash = self._out_int[:, idx]
            terminal = self._terminal_obs[idx]
        else:
            idx, terminal = self._no_idx, self._no_obs
            ret = lap_time = self._no_float
            length = gates = laps = crash = self._no_idx
        return StepOut(self._obs, self._reward, self._flags[0], self._flags[1], idx, terminal,
                       ret, length, gates, laps, lap_time, crash)


for _name in ("states",) + _INT_STATE + _FLOAT_STATE:
    setattr(CompiledRaceCore, _name, _state_view(_name))
del _name


__all__ = ["CompiledRaceCore", "library_files", "quat_to_euler"]
