"""Shared CLI feedback: a rich progress bar for training with live gates and reward."""

from __future__ import annotations

import contextlib
import json
import sys

import click


@contextlib.contextmanager
def training_progress(enabled: bool, total: int | None, label: str = "training"):
    """Yields a callback(steps, total, mean_gates, mean_return) drawing a rich progress bar."""
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = [TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed:,.0f} steps"),
               TextColumn("gates {task.fields[gates]:.1f}"), TextColumn("return {task.fields[ret]:.1f}"),
               TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*columns, transient=False, console=None) as bar:
        task = bar.add_task(label, total=total, gates=0.0, ret=float("nan"))

        def update(steps, _total, gates, ret):
            bar.update(task, completed=steps, gates=gates, ret=ret)

        yield update


def emit(data: dict, as_json: bool, human) -> None:
    """Print `data` as JSON or through the `human` renderer."""
    if as_json:
        click.echo(json.dumps(data, indent=2, default=_default))
    else:
        human(data)


def _default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


def stderr_is_tty() -> bool:
    return sys.stderr.isatty()


class TrainingsBar:
    """A rich progress bar over a run's trainings (evolution, comparison): done/total, ETA.

    Subclasses say what the bar's label is for a progress report `p` (with p.done, p.total).
    """

    def __init__(self, enabled: bool):
        self.enabled, self.bar, self.task = enabled, None, None
        self._last = None

    def describe(self, p) -> str:  # pragma: no cover - overridden
        return ""

    def __call__(self, p) -> None:
        if not self.enabled:
            return
        if not stderr_is_tty():
            self._line(p)
            return
        if self.bar is None:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("trainings"), TimeElapsedColumn(), TextColumn("ETA"),
                                TimeRemainingColumn(), transient=False, console=Console(stderr=True))
            self.bar.start()
            self.task = self.bar.add_task("", total=p.total, completed=p.done)
        self.bar.update(self.task, completed=p.done, total=p.total, description=self.describe(p))

    def _line(self, p) -> None:
        """Without a terminal (a log file, a pipe): one plain line per change, nothing cut off."""
        line = f"{self.describe(p).strip()}  {p.done}/{p.total} trainings"
        if line != self._last:
            click.echo(line, err=True)
            self._last = line

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()
