"""Training recipes: frozen, named sets of training settings (PPO, starts, episodes, shaping).

A recipe fixes every `TrainConfig` field that decides *how* a body learns (PPO's settings, the
network, the start distribution, the episode length and discount, reward shaping, keep-best),
and leaves out what a run chooses for itself (the budget, the seed, the physics, the threads,
the logging and the env backend). `TrainConfig(recipe="race")` takes a recipe's values for
every field it is not given; `config.toml` records the recipe's name and every value, so a
saved training repeats whatever the recipe later becomes. docs/learning.md ("Recipes") says
what each recipe is and the measurements behind it.

- `paper`: the training hexsitl shipped with (the paper's network, reward and start
  distribution as its public code trained, hexsitl's PPO sizes). Never changes; the default.
- `race`: the candidate improvements under measurement (docs/lab/learning-runs.md). It may
  still change until it meets its targets and becomes the default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

#: the recipe of a TrainConfig that names none (and of every config file written before recipes)
DEFAULT_RECIPE = "paper"

#: the TrainConfig fields a run chooses for itself; a recipe sets every other field
RUN_FIELDS = ("steps", "minutes", "seed", "physics", "threads", "tensorboard", "backend", "recipe")


@dataclass(frozen=True)
class Recipe:
    """A named set of training settings.

    Attributes:
        name: the name `--recipe` and `TrainConfig.recipe` take.
        summary: one line saying what it is.
        settings: TrainConfig field -> value, every field but RUN_FIELDS (read-only mapping).
    """

    name: str
    summary: str
    settings: MappingProxyType

    def __getitem__(self, field: str) -> Any:
        return self.settings[field]


def _recipe(name: str, summary: str, settings: dict) -> Recipe:
    return Recipe(name, summary, MappingProxyType(dict(settings)))


#: today's training, field by field (hexsitl 0.2.0's TrainConfig defaults)
PAPER = _recipe("paper", "the paper's network, reward and training starts, hexsitl's PPO sizes", {
    "n_envs": 512, "n_steps": 64, "batch_size": 8192, "n_epochs": 5,
    "learning_rate": 1e-3, "final_learning_rate": 1e-4, "gamma": 0.999, "gae_lambda": 0.95,
    "clip_range": 0.2, "ent_coef": 0.0, "vf_coef": 0.5, "max_grad_norm": 0.5,
    "net_arch": (64, 64, 64), "log_std_init": 0.0, "hover_bias": False, "normalize_obs": True,
    # starts: the public code's (before a random gate) plus 0.2 m of position noise
    "start_random": True, "random_gate": 1.0, "gate_offset": 1.0,
    "start_position": (0.2, 0.2, 0.2), "start_velocity": (0.5, 0.5, 0.5),
    "start_attitude": (math.pi / 9, math.pi / 9, math.pi), "start_rates": (0.1, 0.1, 0.1),
    "rest_start": 0.0, "gate_speed": (0.0, 0.0),
    "bounds_margin": (2.0, 2.0, 4.5), "episode_steps": 1200, "gate_bonus": 0.0,
    "keep_best_every": None,
})

#: the candidate improvements (docs/learning.md, "Recipes", lists each difference and why)
RACE = _recipe("race", "candidate: hover bias, less action noise, fitness starts, the fitness box, "
               "4x the updates, a gate bonus, keep-best", {
    **PAPER.settings,
    # a quarter of the episodes start where the fitness flight starts, exactly (at rest, level)
    "rest_start": 0.25,
    # the fitness flight's own box: in a wider one (the paper recipe's, down to the ground) the
    # turn-arounds learn to dip under the fitness box's floor (docs/lab/learning-runs.md)
    "bounds_margin": (0.0, 0.0, 0.0),
    # the fresh policy's mean action hovers, and its action noise starts at 0.37 instead of 1:
    # training episodes then survive (7-12 s instead of 1 s at 4 M steps on shuttlerun and slalom)
    "hover_bias": True,
    "log_std_init": -1.0,
    # four times the gradient steps per rollout (10 epochs of 4096-sample minibatches instead
    # of 5 of 8192): worst seed at 4 M steps 11 / 19 gates on shuttlerun / slalom against 2 / 4
    "n_epochs": 10,
    "batch_size": 4096,
    # 3 reward per gate passed on top of the paper's reward (its main term stays): at 8 M steps,
    # seeds 0-2, circle 70 / 63 / 59, figure8 55 / 49 / 45, slalom 35 / 34 / 40, shuttlerun
    # 29 / 24 / 31 gates, against 39 / 47 / 38, 23 / 36 / 20 and seed 0's 29 and 27 without it
    "gate_bonus": 3.0,
    "keep_best_every": 1_000_000,
})

RECIPES: MappingProxyType = MappingProxyType({r.name: r for r in (PAPER, RACE)})


def recipe(name: str) -> Recipe:
    """The recipe called `name`; KeyError naming the known ones otherwise."""
    try:
        return RECIPES[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown recipe {name!r}; known: {', '.join(RECIPES)}") from None


__all__ = ["DEFAULT_RECIPE", "PAPER", "RACE", "RECIPES", "RUN_FIELDS", "Recipe", "recipe"]
