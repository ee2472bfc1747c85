"""One writer per run folder: an exclusive advisory lock on a file, released when the process ends."""

from __future__ import annotations

from pathlib import Path

from hexsitl.errors import RunStoreError


def hold_lock(lock_file: Path, folder: Path):
    """Open and lock `lock_file` exclusively (kill -9 releases it); RunStoreError if held elsewhere.

    Returns the open handle: keep it for as long as the lock is needed.
    """
    handle = open(lock_file, "a+")
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return handle
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise RunStoreError(f"{folder} is being run by another process") from None
    return handle
