"""The gymnasium env `hexsitl/GateRace-v0`: one racing env over the batched core (batch of 1)."""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from hexsitl.env.config import CrashReason, EnvConfig
from hexsitl.env.factory import make_core


class GateRaceEnv(gymnasium.Env):
    """Fly a body through a track's gates.

    Args:
        airframe: an Airframe or a bundled name / path (default "hexacopter").
        track: a Track or a bundled name / path (default "circle").
        config: the EnvConfig (or pass `physics="paper" | "realistic"`).
    Observation: (16,) float32, see hexsitl.observation. Action: (n,) in [-1, 1], mapped to
    motor commands U = (a + 1) / 2.
    """

    metadata = {"render_modes": []}

    def __init__(self, airframe="hexacopter", track="circle", config: EnvConfig | None = None,
                 physics: str | None = None, backend: str = "auto"):
        if config is None:
            config = EnvConfig(physics=physics) if physics else EnvConfig()
        self.core = make_core(airframe, track, config, n_envs=1, seed=0, backend=backend)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.core.obs_size,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (self.core.n_act,), np.float32)
        self._obs = None
        self._seed = 0
        self._ended = False  # the last step ended an episode (the core has auto-reset)

    def reset(self, *, seed=None, options=None):
        """Start an episode; returns (obs (16,) float32, {}).

        With a seed (or on the first call) the core restarts its episode count from that seed
        (default 0). After an episode ended, a reset without a seed returns the start the core
        already auto-reset into, so reset/step loops see the same starts as env 0 of a RaceVecEnv
        with the same seed. In mid-episode, a reset without a seed restarts from the last seed.
        """
        super().reset(seed=seed)
        if seed is not None:
            self._seed = int(seed)
        if seed is not None or self._obs is None or not self._ended:
            self._obs = self.core.reset(self._seed)
        self._ended = False
        return self._obs[0].astype(np.float32), {}

    def step(self, action):
        out = self.core.step(np.asarray(action, dtype=np.float64)[None, :])
        self._obs = out.obs
        self._ended = bool(out.done_idx.size)
        terminated, truncated = bool(out.terminated[0]), bool(out.truncated[0])
        info = {}
        obs = out.obs[0]
        if out.done_idx.size:
            obs = out.terminal_obs[0]
            lap = float(out.ep_lap_time[0])
            info = {"gates": int(out.ep_gates[0]), "laps": int(out.ep_laps[0]),
                    "lap_time": lap if lap == lap else None,
                    "crash": CrashReason(int(out.ep_crash[0])).name.lower(),
                    "episode_return": float(out.ep_return[0])}
        return obs.astype(np.float32), float(out.reward[0]), terminated, truncated, info
