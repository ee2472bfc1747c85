"""What `hexsitl optimal MODEL|RUN` solves: a body, its default track and physics from a name, file or run."""

from __future__ import annotations

from pathlib import Path

from hexsitl.learning import artifacts as art
from hexsitl.models.airframe import Airframe
from hexsitl.tracks import Track


def resolve_body(source: str) -> tuple[Airframe, Track | str | None, str | None]:
    """(airframe, default track (a Track, a path) or None, default physics name or None) of MODEL|RUN.

    source: a bundled airframe name or airframe TOML path; a training folder (its airframe.toml,
    track.toml and physics); or a policy .onnx file (its metadata's body, track and physics).
    Raises the hexsitl error of whatever cannot be read (one line at the CLI).
    """
    path = Path(source)
    if path.suffix == ".onnx":
        from hexsitl.policy.onnx import OnnxPolicy  # onnxruntime: the onnx extra, imported only for a policy

        pol = OnnxPolicy(path)
        return pol.airframe, pol.track, pol.physics_config.physics.value
    if path.is_dir():
        from hexsitl.learning.config import TrainConfig

        run = art.check_run_dir(path)
        physics = TrainConfig.load(run / art.CONFIG).physics
        return Airframe.load(run / art.AIRFRAME), str(run / art.TRACK), str(physics)
    return Airframe.load(source), None, None
