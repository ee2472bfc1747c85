"""Measured trainings of the learning grid and study: one (recipe, track, seed, body) cell each.

A cell trains one body on one track from one seed to its step budget, evaluating the paper's
fitness (the deterministic 12 s flight from the track's start, at rest) every `eval_every`
env steps with keep-best (`TrainConfig.keep_best_every`; the evaluations draw no random
numbers, so they do not change the training). `gates_at(record, budget)` is then what a
keep-best training would have kept by `budget` steps of that same training: the best
evaluation at or before it. (The learning rate decays over the cell's whole budget, so the
gates at 4 M steps of a 16 M-step cell are not those of a 4 M-step training.)

Used by benchmarks/grid_learning.py (the grid of docs/learning.md) and
benchmarks/study_learning.py (the optuna study); the records are plain JSON-ready dicts.
"""

from __future__ import annotations

import hashlib
import json
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from hexsitl.learning import TrainConfig, train
from hexsitl.learning import artifacts as art
from hexsitl.learning.recipes import RUN_FIELDS
from hexsitl.models.dynamics import Physics, PhysicsConfig

#: the gates in the 12 s fitness flight each track's target asks of every seed at 16 M steps
TARGETS = {"circle": 54, "figure8": 45, "slalom": 40, "shuttlerun": 10}
TRACKS = tuple(TARGETS)
#: the budgets the grid reports (env steps)
BUDGETS = (4_000_000, 8_000_000, 12_000_000, 16_000_000)


@dataclass(frozen=True)
class Cell:
    """One training: recipe (+ TrainConfig overrides as sorted (field, value) pairs), track, seed, body."""

    recipe: str
    track: str
    seed: int
    body: str = "hexacopter"
    physics: str = "paper"
    steps: int = 16_000_000
    eval_every: int = 1_000_000
    overrides: tuple = ()

    @property
    def label(self) -> str:
        """The recipe and its overrides, e.g. "race" or "race+gamma=0.99"."""
        return self.recipe + "".join(f"+{k}={json.dumps(v)}" for k, v in self.overrides)

    @property
    def key(self) -> str:
        """Identity of the cell in a results file: its label, track, body, seed, budget and a digest
        of every training setting (so a recipe that changed is not mistaken for its old self)."""
        return f"{self.label}|{self.physics}|{self.track}|{self.body}|seed={self.seed}|steps={self.steps}" \
               f"|every={self.eval_every}|settings={settings_digest(self.config())}"

    def config(self, threads: int | str = 1) -> TrainConfig:
        return TrainConfig(recipe=self.recipe, steps=self.steps, seed=self.seed, physics=self.physics,
                           threads=threads, **{**dict(self.overrides), "keep_best_every": self.eval_every})


def settings_digest(config: TrainConfig) -> str:
    """A short digest of a config's training settings (every field but the run's own)."""
    settings = {k: v for k, v in config.to_dict().items() if k not in RUN_FIELDS}
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]


def freeze(overrides: dict) -> tuple:
    """Overrides as sorted (field, value) pairs, lists as tuples (a Cell's `overrides`)."""
    return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in overrides.items()))


def training_rate(out_dir, last_fraction: float = 0.1, dt: float = 0.01) -> tuple[float, float]:
    """(gates per 12 s, mean episode length in s) of the training episodes in the last
    `last_fraction` of a training's steps. Short crashing episodes extrapolate to many gates per
    12 s: read the rate with the length."""
    ep = art.read_episodes(Path(out_dir) / art.EPISODES)
    if ep["step"].size == 0:
        return 0.0, 0.0
    late = ep["step"] >= (1.0 - last_fraction) * ep["step"].max()
    seconds = ep["length"][late].sum() * dt
    return float(ep["gates"][late].sum() / max(seconds, 1e-9) * 12.0), float(ep["length"][late].mean() * dt)


def run_cell(cell: Cell, out_dir, threads: int | str = 1, progress=None) -> dict:
    """Train `cell` into `out_dir` (replaced) and return its record (JSON-ready)."""
    config = cell.config(threads)
    t0 = time.time()
    res = train(cell.body, cell.track, config, out_dir, force=True, progress=progress)
    summary = json.loads((Path(out_dir) / art.SUMMARY).read_text())
    rate, length = training_rate(out_dir, dt=PhysicsConfig(Physics.parse(config.physics)).dt)
    return {"key": cell.key, "label": cell.label, "recipe": cell.recipe, "overrides": dict(cell.overrides),
            "track": cell.track, "body": cell.body, "seed": cell.seed, "physics": cell.physics,
            "steps": res.steps, "eval_every": cell.eval_every, "rollout": config.n_envs * config.n_steps,
            "seconds": round(res.seconds, 1), "wall_seconds": round(time.time() - t0, 1),
            "threads": res.threads, "checkpoints": summary["checkpoints"], "kept": res.kept,
            "train_gates_per_12s": round(rate, 2), "train_episode_s": round(length, 2),
            "settings": {k: v for k, v in config.to_dict().items() if k not in RUN_FIELDS},
            "date": time.strftime("%Y-%m-%d", time.gmtime())}


def gates_at(record: dict, budget: int) -> int | None:
    """Gates of the policy keep-best holds after `budget` env steps of the cell; None past its end."""
    if record["steps"] + record["rollout"] <= budget:
        return None
    seen = [c["gates"] for c in record["checkpoints"] if c["steps"] < budget + record["rollout"]]
    return max(seen) if seen else None


def worst_over_median(values) -> float | None:
    """The worst value over the median (1.0 when all agree; None without values or a zero median)."""
    values = [v for v in values if v is not None]
    if not values:
        return None
    median = statistics.median(values)
    return None if median <= 0 else min(values) / median


def score(records, budget: int) -> float:
    """The study's objective: the worst cell's gates at `budget` as a fraction of its track's target."""
    return min((gates_at(r, budget) or 0) / TARGETS.get(r["track"], 1) for r in records)


def load_results(path) -> list[dict]:
    path = Path(path)
    return json.loads(path.read_text())["cells"] if path.is_file() else []


def find_record(records, cell: Cell, threads: int | str | None = None) -> dict | None:
    """The record of a training the same as `cell`'s, or None: the same body, track, physics,
    seed, budget and evaluations, and settings equal in value (3 and 3.0 alike), whatever recipe
    name and overrides spelled them; with an int `threads`, trained on that many threads too (torch's
    sums change with them)."""
    where = cell.key.rsplit("|", 7)[1:-1]  # physics, track, body, seed, steps, every
    settings = json.loads(json.dumps({k: v for k, v in cell.config().to_dict().items() if k not in RUN_FIELDS}))
    return next((r for r in records if r["key"].rsplit("|", 7)[1:-1] == where and r.get("settings") == settings
                 and (not isinstance(threads, int) or r.get("threads") == threads)), None)


def append_result(path, record: dict) -> None:
    """Add (or replace, by key) a record in the results file, written whole each time.

    Safe for several processes appending to one file (two queues of a grid side by side): the
    read-modify-write holds an exclusive lock on `<path>.lock`, and the new text is written to a
    per-process temporary file that replaces the old one atomically."""
    import fcntl
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        cells = [c for c in load_results(path) if c["key"] != record["key"]] + [record]
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"cells": cells}, indent=1) + "\n")
        tmp.replace(path)


def _canonical(record: dict) -> str:
    """A record's training settings as text equal for equal values (3 and 3.0 alike); its label for a
    record without settings."""
    settings = record.get("settings")
    if settings is None:
        return "label:" + record["label"]

    def norm(v):
        if isinstance(v, bool) or v is None or isinstance(v, str):
            return v
        if isinstance(v, (int, float)):
            return float(v)
        if isinstance(v, (list, tuple)):
            return [norm(x) for x in v]
        if isinstance(v, dict):
            return {k: norm(x) for k, x in v.items()}
        return v

    return json.dumps(norm(settings), sort_keys=True)


def table(records, budgets=BUDGETS, optima: dict | None = None) -> str:
    """Markdown table: a row per (label, physics, track, body, seed), gates at each budget, then a
    worst/median row per (label, physics, track, body).

    optima: (body, track, physics) -> the body's optimal fitness (None: not known); when given, the
    worst rows end with the median and the worst seed at the last budget as shares of it."""
    head = "| recipe | track | body | seed | " + " | ".join(f"{b / 1e6:g} M" for b in budgets) \
           + " | training: gates per 12 s, episode s |" + (" median, worst / optimum |" if optima is not None else "") \
           + "\n|" + "---|" * (5 + len(budgets) + (optima is not None)) + "\n"
    rows = []
    # one group per training setting (equal in value), named by its shortest label: a study's cell and a
    # grid's cell of one recipe spelled two ways are seeds of one group
    same: dict[str, str] = {}
    for r in records:
        name = same.setdefault(_canonical(r), r["label"])
        same[_canonical(r)] = min(name, r["label"], key=lambda x: (len(x), x))
    # a name two settings share (a recipe that changed: old and new "race") gets its settings digest
    taken: dict[str, int] = {}
    for name in same.values():
        taken[name] = taken.get(name, 0) + 1
    digest = {c: next(r["key"].rsplit("settings=", 1)[-1] for r in records if _canonical(r) == c) for c in same}
    same = {c: n if taken[n] == 1 else f"{n} [settings {digest[c]}]" for c, n in same.items()}
    groups: dict[tuple, list[dict]] = {}
    for r in sorted(records, key=lambda r: (same[_canonical(r)], r["physics"], r["track"], r["body"], r["seed"])):
        groups.setdefault((same[_canonical(r)], r["physics"], r["track"], r["body"]), []).append(r)
    for (label, physics, track, body), rs in groups.items():
        name = label if physics == "paper" else f"{label} ({physics})"
        for r in rs:
            cells = [gates_at(r, b) for b in budgets]
            rows.append(f"| {name} | {track} | {body} | {r['seed']} | "
                        + " | ".join("" if g is None else str(g) for g in cells)
                        + f" | {r['train_gates_per_12s']:.1f}, {r.get('train_episode_s', float('nan')):.2f} |"
                        + ("" if optima is None else " |"))
        ratios = [worst_over_median([gates_at(r, b) for r in rs]) for b in budgets]
        worst = [min((g for g in (gates_at(r, b) for r in rs) if g is not None), default=None) for b in budgets]
        share = ""
        if optima is not None:
            best = optima.get((body, track, physics))
            last = [g for g in (gates_at(r, budgets[-1]) for r in rs) if g is not None]
            share = " - |" if not best or not last else \
                f" {100 * float(statistics.median(last)) / best:.0f} %, {100 * min(last) / best:.0f} % of {best} |"
        rows.append(f"| {name} | {track} | {body} | worst (worst/median) | "
                    + " | ".join("" if w is None else f"**{w}** ({'-' if q is None else f'{q:.2f}'})"
                                 for w, q in zip(worst, ratios)) + " | |" + share)
    return head + "\n".join(rows)


__all__ = ["BUDGETS", "Cell", "TARGETS", "TRACKS", "append_result", "find_record", "freeze", "gates_at",
           "load_results",
           "run_cell", "score", "table", "training_rate", "worst_over_median"]
