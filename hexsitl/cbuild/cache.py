"""The folder of compiled C libraries: its layout, the per-key lock, leftovers, info and clear.

The cache lives in `platformdirs.user_cache_dir("hexsitl")/clib` (override with the environment
variable HEXSITL_CACHE_DIR). `hexsitl.cbuild.library` names each library by a key that hashes everything
that changes the binary; for each key the folder holds:

- `<name>-<key>.so` the library, moved into place with `os.replace` (never half-written);
- `<name>-<key>.src/` its sources, kept for inspection (also after a failed compile);
- `<name>-<key>.lock` a lock file: the process holding its `flock` is the only one compiling
  that key, so N processes that start cold at once compile it once (the others wait, then
  load the file the first one wrote);
- `.<name>-<key>.tmp-*` the work folder of a compile in progress. A compile that was killed
  leaves one behind; the next build of that key removes it (it holds the lock, so nobody else
  is using it), and `hexsitl cache clear` (`clear_cache`) removes every unlocked one.
"""

from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: os.replace alone keeps loads safe
    _HAVE_FCNTL = False
else:
    _HAVE_FCNTL = True

LIBRARY_SUFFIX = ".so"
SOURCES_SUFFIX = ".src"
LOCK_SUFFIX = ".lock"
WORK_MARK = ".tmp-"


def cache_dir() -> Path:
    """Folder of compiled libraries (created on demand)."""
    root = os.environ.get("HEXSITL_CACHE_DIR")
    if not root:
        import platformdirs

        root = platformdirs.user_cache_dir("hexsitl")
    path = Path(root) / "clib"
    path.mkdir(parents=True, exist_ok=True)
    return path


# ---- locking and leftovers ------------------------------------------------------------------
@contextmanager
def key_lock(folder: Path, stem: str, blocking: bool = True):
    """Hold the lock of one cache key; yields False (without holding it) when `blocking` is
    False and another process holds it. A lock file that `clear_cache` removed while this
    process waited is noticed (its inode changed) and the new one taken instead."""
    if not _HAVE_FCNTL:  # pragma: no cover
        yield True
        return
    path = folder / f"{stem}{LOCK_SUFFIX}"
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            yield False
            return
        try:
            current = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)
    try:
        yield True
    finally:
        os.close(fd)


def leftovers(folder: Path, stem: str) -> list[Path]:
    """Work folders of compiles of `stem` (killed ones, when the caller holds the key's lock)."""
    return sorted(folder.glob(f".{stem}{WORK_MARK}*"))


def remove(path: Path):
    """Remove a file or a folder tree (a missing one is no error)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


# ---- seeing and clearing the cache ----------------------------------------------------------
@dataclass(frozen=True)
class CacheEntry:
    """One compiled library of the cache."""

    name: str       # the stem's name part, e.g. "step-realistic6"
    path: Path
    size: int       # bytes of the library and its kept sources
    modified: float


@dataclass(frozen=True)
class CacheInfo:
    """What the cache holds: libraries, leftovers of killed compiles and the bytes in all."""

    folder: Path
    entries: tuple[CacheEntry, ...]
    leftovers: tuple[Path, ...]
    total_bytes: int


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size if path.exists() else 0


def _stem_of(path: Path) -> str | None:
    """The cache key stem a file belongs to, or None for a file of another layout."""
    name = path.name
    if name.startswith("."):
        return name[1:name.index(WORK_MARK)] if WORK_MARK in name else None
    for suffix in (LIBRARY_SUFFIX, SOURCES_SUFFIX, LOCK_SUFFIX):
        if name.endswith(suffix):
            return name[:-len(suffix)]
    return None


@contextmanager
def _unlocked(folder: Path, stem: str | None):
    """True while no process compiles `stem` (holding its lock); None stems are always free."""
    if stem is None:
        yield True
        return
    with key_lock(folder, stem, blocking=False) as free:
        yield free


def cache_info() -> CacheInfo:
    """The libraries in the cache and the leftovers of compiles no process is running."""
    folder = cache_dir()
    entries, found, total = [], [], 0
    for path in sorted(folder.iterdir()):
        size = _size(path)
        total += size
        if path.name.endswith(LIBRARY_SUFFIX) and not path.name.startswith("."):
            stem = _stem_of(path)
            assert stem is not None  # a library's name always holds its stem
            size += _size(folder / f"{stem}{SOURCES_SUFFIX}")
            entries.append(CacheEntry(stem.rsplit("-", 1)[0], path, size, path.stat().st_mtime))
        elif path.name.startswith("."):
            with _unlocked(folder, _stem_of(path)) as free:
                if free:
                    found.append(path)
    return CacheInfo(folder, tuple(entries), tuple(found), total)


def clear_cache() -> int:
    """Remove every library, kept source, leftover and lock whose key no process is compiling
    now; returns how many files or folders were removed. Libraries loaded by running processes
    stay usable (their mapping outlives the file). This process's loaded handles are not
    touched: `hexsitl.cbuild.library.clear_cache` also forgets them."""
    folder = cache_dir()
    removed = 0
    by_stem: dict[str | None, list[Path]] = {}
    for path in folder.iterdir():
        by_stem.setdefault(_stem_of(path), []).append(path)
    for stem, paths in by_stem.items():
        lock = None if stem is None else f"{stem}{LOCK_SUFFIX}"
        with _unlocked(folder, stem) as free:
            if not free:
                continue  # a compile of this key is running
            for path in paths:
                if path.name != lock:
                    remove(path)
                    removed += 1
            if lock is not None:
                (folder / lock).unlink(missing_ok=True)  # while still held
    return removed
