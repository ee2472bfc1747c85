"""A stable-baselines3 VecEnv over a batched racing core (no per-env Python stepping)."""

from __future__ import annotations

import time

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from hexsitl.env.config import CrashReason


class RaceVecEnv(VecEnv):
    """SB3 VecEnv of `core.n_envs` racing envs; episode results are recorded in `episodes`.

    `episodes` is a list of dicts (step, return, length, gates, laps, lap_time, crash) in the
    order episodes finished; `step` is the total env steps taken when it ended.
    """

    def __init__(self, core):
        self.core = core
        obs_space = spaces.Box(-np.inf, np.inf, (core.obs_size,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (core.n_act,), np.float32)
        self.render_mode = None  # no rendering; SB3 reads it in __init__ and warns when absent
        super().__init__(core.n_envs, obs_space, act_space)
        self._actions = None
        self.total_steps = 0
        self.episodes: list[dict] = []
        self._t0 = time.time()

    def reset(self):
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
        obs = self.core.reset(seed)
        self._reset_seeds()
        return obs.astype(np.float32)

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        out = self.core.step(self._actions)
        self.total_steps += self.num_envs
        dones = out.terminated | out.truncated
        infos = [{} for _ in range(self.num_envs)]
        now = time.time() - self._t0
        for k, i in enumerate(out.done_idx.tolist()):
            lap = float(out.ep_lap_time[k])
            info = infos[i]
            info["terminal_observation"] = out.terminal_obs[k].astype(np.float32)
            info["TimeLimit.truncated"] = bool(out.truncated[i])
            info["episode"] = {"r": float(out.ep_return[k]), "l": int(out.ep_length[k]), "t": now}
            info["gates"] = int(out.ep_gates[k])
            info["crash"] = CrashReason(int(out.ep_crash[k])).name.lower()
            self.episodes.append({"step": self.total_steps, "return": float(out.ep_return[k]),
                                  "length": int(out.ep_length[k]), "gates": int(out.ep_gates[k]),
                                  "laps": int(out.ep_laps[k]), "lap_time": lap if lap == lap else None,
                                  "crash": info["crash"]})
        return out.obs.astype(np.float32), out.reward.astype(np.float32), dones, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))
