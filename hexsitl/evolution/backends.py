"""Where trainings run: inline, a local process pool whose workers die with the parent, or Ray tasks.

Every backend takes a batch of IndividualTasks and yields (task, Finished) as they complete.
Results do not depend on the backend: each task carries its own seed and thread count.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from hexsitl.errors import HexsitlError, TrainingError
from hexsitl.evolution.config import Backend, ExecutionConfig
from hexsitl.evolution.evaluator import run_task, set_thread_count, unpack_artefacts
from hexsitl.evolution.task import Finished, IndividualTask

_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> None:
    """Make this worker process end when its parent ends (kill -9 included)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - exotic libc
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watchdog():  # belt and braces (non-Linux, or a parent thread that ended)
        while True:
            time.sleep(1.0)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watchdog, name="hexsitl-parent-watchdog", daemon=True).start()


def _worker_init(parent_pid: int, threads: int) -> None:
    """Process-pool worker initializer: parent-death link, thread count, Ctrl-C left to the parent."""
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    set_thread_count(threads)


class InlineBackend:
    """Runs every training in this process, one after the other (debugging, tests)."""

    name = "inline"

    def __init__(self, evaluator: str, window: int):
        self.evaluator, self.window = evaluator, window

    def run(self, tasks: Sequence[IndividualTask]) -> Iterator[tuple[IndividualTask, Finished]]:
        for task in tasks:
            yield task, run_task(self.evaluator, task, self.window)

    def abort(self) -> None:
        pass

    def close(self) -> None:
        pass


class LocalBackend:
    """A process pool of `workers` spawned interpreters; each training uses its task's threads."""

    name = "local"

    def __init__(self, evaluator: str, window: int, workers: int, threads: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.evaluator, self.window, self.workers = evaluator, window, workers
        self._pool = ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init, initargs=(os.getpid(), threads))

    def run(self, tasks: Sequence[IndividualTask]) -> Iterator[tuple[IndividualTask, Finished]]:
        from concurrent.futures import FIRST_COMPLETED, wait

        pending = {self._pool.submit(run_task, self.evaluator, t, self.window): t for t in tasks}
        while pending:
            done, _ = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            for future in sorted(done, key=lambda f: pending[f].key):
                task = pending.pop(future)
                exc = future.exception()
                if exc is not None:
                    self.abort()
                    if isinstance(exc, HexsitlError):
                        raise exc
                    raise TrainingError(f"training {task.key} failed: {type(exc).__name__}: {exc}") from exc
                yield task, future.result()

    def abort(self) -> None:
        """Stop the pool now: kill the workers (their trainings restart on resume)."""
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        for p in processes:
            if p.is_alive():
                p.kill()
        self._pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            p.join(timeout=5)

    def close(self) -> None:
        self._pool.shutdown(wait=True)


def _ray_task(evaluator: str, task: IndividualTask, window: int, warm: bytes | None = None) -> Finished:
    """A training on a Ray worker; `warm`: the zipped policy folder an inheriting task starts from."""
    set_thread_count(task.threads)
    if warm is None:
        return run_task(evaluator, task, window, ship=True)
    import dataclasses
    import tempfile

    with tempfile.TemporaryDirectory(prefix="hexsitl-warm-") as folder:
        unpack_artefacts(warm, folder)
        return run_task(evaluator, dataclasses.replace(task, warm_start=folder), window, ship=True)


def _warm_artefacts(task: IndividualTask) -> bytes | None:
    """The parent's policy folder of an inheriting task, zipped for a worker on another machine."""
    if task.warm_start is None:
        return None
    from hexsitl.evolution.evaluator import zip_dir

    return zip_dir(Path(task.warm_start))


class RayBackend:
    """Trainings as Ray tasks (num_cpus = threads each) on a Ray cluster, artefacts shipped back.

    Connects to `address`, or to an already initialised Ray, or starts a local Ray instance.
    """

    name = "ray"

    def __init__(self, evaluator: str, window: int, threads: int, address: str | None = None):
        from hexsitl.errors import require

        ray = require("ray", "ray")
        self._ray, self.evaluator, self.window = ray, evaluator, window
        self._owns = not ray.is_initialized()
        if self._owns:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        self._remote = ray.remote(num_cpus=threads, max_retries=0)(_ray_task)
        self._pending: dict = {}

    def run(self, tasks: Sequence[IndividualTask]) -> Iterator[tuple[IndividualTask, Finished]]:
        ray = self._ray
        self._pending = pending = {self._remote.remote(self.evaluator, t, self.window, _warm_artefacts(t)): t
                                   for t in tasks}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in done:
                task = pending.pop(ref)
                try:
                    finished = ray.get(ref)
                except Exception as exc:
                    cause = getattr(exc, "cause", None)
                    if isinstance(cause, HexsitlError):
                        raise cause from None
                    raise TrainingError(f"training {task.key} failed: {exc}") from exc
                unpack_artefacts(finished.artefacts, task.out_dir)
                yield task, Finished(finished.outcome, finished.dynamics, finished.host,
                                     finished.pid, finished.seconds, None)

    def abort(self) -> None:
        """Cancel the trainings still pending (they restart on resume)."""
        for ref in list(self._pending):
            self._ray.cancel(ref, force=True)
        self._pending = {}

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()


#: any of the three backends (each has run, abort and close)
TrainingBackend = InlineBackend | LocalBackend | RayBackend


def make_backend(execution: ExecutionConfig, evaluator: str, window: int, threads: int) -> TrainingBackend:
    """The backend an ExecutionConfig names."""
    if execution.backend is Backend.INLINE:
        return InlineBackend(evaluator, window)
    if execution.backend is Backend.RAY:
        return RayBackend(evaluator, window, threads, execution.address)
    return LocalBackend(evaluator, window, execution.resolved_workers(threads), threads)


__all__ = ["InlineBackend", "LocalBackend", "RayBackend", "TrainingBackend", "make_backend"]
