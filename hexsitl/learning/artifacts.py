"""The training folder: what `train` writes and `evaluate`/`export`/`sitl` read back."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexsitl import layout
from hexsitl.errors import FileFormatError, TrainingError

# the training folder's file names (their home is hexsitl.layout)
MODEL = layout.MODEL
NORMALISATION = layout.NORMALISATION
CONFIG = layout.TRAIN_CONFIG
AIRFRAME = layout.AIRFRAME
TRACK = layout.TRACK
EPISODES = layout.EPISODES
SUMMARY = layout.SUMMARY
EPISODE_FIELDS = ("step", "return", "length", "gates", "laps", "lap_time", "crash")


@dataclass(frozen=True)
class Normalisation:
    """Observation normalisation: clip((obs - mean) / sqrt(var + eps), -clip, clip).

    count: observations the running statistics were estimated from (what a warm-started
    training continues from); 0 when unknown (files written before it was saved).
    """

    mean: np.ndarray
    var: np.ndarray
    clip: float = 10.0
    eps: float = 1e-8
    count: float = 0.0

    def apply(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.eps), -self.clip, self.clip)

    @classmethod
    def identity(cls, size: int) -> Normalisation:
        return cls(np.zeros(size), np.ones(size) - 1e-8, clip=np.inf, eps=1e-8)

    def save(self, path) -> None:
        np.savez(path, mean=self.mean, var=self.var, clip=self.clip, eps=self.eps, count=self.count)

    @classmethod
    def load(cls, path) -> Normalisation:
        """Read a normalisation.npz; FileFormatError if it is not one (damaged, foreign, NaN, ...)."""
        try:
            with np.load(path, allow_pickle=False) as f:
                count = float(f["count"]) if "count" in f.files else 0.0
                norm = cls(np.asarray(f["mean"], dtype=float), np.asarray(f["var"], dtype=float),
                           float(f["clip"]), float(f["eps"]), count)
        except (OSError, ValueError, KeyError, TypeError, EOFError) as exc:
            problem = f"missing entry {exc}" if isinstance(exc, KeyError) else "not a readable .npz file"
            raise FileFormatError(path, None, f"not an observation normalisation ({problem})") from None
        norm.check(path)
        return norm

    def check(self, path=None) -> None:
        """FileFormatError unless mean and var are equal-length finite vectors, var >= 0, clip > 0."""
        m, v = self.mean, self.var
        if m.ndim != 1 or v.shape != m.shape or not m.size:
            raise FileFormatError(path, None, f"normalisation mean {m.shape} and var {v.shape} must be "
                                              "vectors of one length")
        if not (np.isfinite(m).all() and np.isfinite(v).all() and (v >= 0).all()):
            raise FileFormatError(path, None, "normalisation mean and var must be finite, var >= 0")
        if not (self.clip > 0 and np.isfinite(self.eps) and self.eps >= 0 and self.count >= 0):
            raise FileFormatError(path, None, f"normalisation clip {self.clip} must be > 0 and eps "
                                              f"{self.eps}, count {self.count} finite and >= 0")


def write_episodes(path, episodes: list[dict]) -> None:
    """CSV of every finished training episode in order (the learning-dynamics input)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=EPISODE_FIELDS)
        w.writeheader()
        for e in episodes:
            w.writerow({k: ("" if e.get(k) is None else e.get(k)) for k in EPISODE_FIELDS})


def read_episodes(path) -> dict[str, np.ndarray]:
    """Columns of episodes.csv as arrays (lap_time nan where no lap)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in ("step", "length", "gates", "laps"):
        out[k] = np.array([int(r[k]) for r in rows], dtype=np.int64)
    out["return"] = np.array([float(r["return"]) for r in rows])
    out["lap_time"] = np.array([float(r["lap_time"]) if r["lap_time"] else np.nan for r in rows])
    out["crash"] = np.array([r["crash"] for r in rows])
    return out


def check_run_dir(run_dir) -> Path:
    """A training folder with every artefact, or TrainingError naming what is missing."""
    run_dir = Path(run_dir)
    if run_dir.is_file():
        raise TrainingError(f"{run_dir} is a file, not a training folder (give the folder `hexsitl train "
                            "--out` wrote, or a .onnx policy file)")
    if not run_dir.is_dir():
        raise TrainingError(f"{run_dir}: no such training folder")
    if (run_dir / layout.RUN_STORE).is_file():
        raise TrainingError(f"{run_dir} is an evolution run, not a training folder; take out its best body "
                            f"with `hexsitl runs best {run_dir} --out DIR` and use DIR")
    if (run_dir / layout.COMPARE_CONFIG).is_file():
        raise TrainingError(f"{run_dir} is a comparison, not a training folder (its report is in "
                            f"{run_dir / layout.REPORT_DIR})")
    missing = [n for n in (MODEL, CONFIG, AIRFRAME, TRACK) if not (run_dir / n).is_file()]
    if missing:
        raise TrainingError(f"{run_dir}: not a trained policy folder (missing {', '.join(missing)})")
    return run_dir


def read_summary(run_dir) -> dict:
    p = Path(run_dir) / SUMMARY
    return json.loads(p.read_text()) if p.is_file() else {}
