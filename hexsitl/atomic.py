"""Outputs that lose nothing: refuse a target that holds something (unless forced), write a
temporary sibling, and rename it into place only when everything is written.

Every command that writes a folder or a file a user keeps goes through `output_folder` or
`output_file`::

    with output_folder(out, force=force) as tmp:
        write_everything_into(tmp)
    # here `out` holds the complete result; after an exception it is as it was

A failure (an error, Ctrl-C) removes the temporary sibling and any parent folders it created,
so the target and everything around it stay byte-identical. `force` replaces an existing
target only at the very end, by renames in the same folder.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from hexsitl.errors import OutputError

_TMP = ".{name}.hexsitl-tmp-{pid}"
_OLD = ".{name}.hexsitl-old-{pid}"


def _sibling(target: Path, pattern: str) -> Path:
    return target.parent / pattern.format(name=target.name, pid=os.getpid())


def _path(target, kind: str) -> Path:
    text = os.fspath(target)
    if not str(text).strip():
        raise OutputError(f"the output {kind} is an empty path")
    return Path(text)


def _check_parent(target: Path) -> None:
    """The nearest existing ancestor of `target` must be a folder."""
    for parent in target.parents:
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise OutputError(f"{target}: {parent} is a file, not a folder")
            return


def _check_protected(target: Path, protect) -> None:
    """Neither the current folder nor an input may be the target or inside it."""
    resolved = target.resolve()
    for keep, what in [(Path.cwd(), "the current folder"), *((Path(p), f"the input {p}") for p in protect)]:
        keep = keep.resolve()
        if keep == resolved or resolved in keep.parents:
            raise OutputError(f"{target}: would replace {what}; name a new folder")


def check_folder_target(target, *, force: bool = False, protect=()) -> Path:
    """`target` as a Path if a folder may be written there, else OutputError saying why.

    Refused: a file, a folder that holds something (unless `force`), a path under a file, the
    current folder or one of the `protect` paths (the command's inputs) or a folder holding them.
    """
    target = _path(target, "folder")
    _check_parent(target)
    _check_protected(target, protect)
    if target.is_symlink() and not target.exists():
        raise OutputError(f"{target}: a broken symbolic link; remove it or name another folder")
    if target.exists():
        if not target.is_dir():
            raise OutputError(f"{target} is a file, not a folder; name a new folder")
        if not force and any(target.iterdir()):
            raise OutputError(f"{target} exists and is not empty; name a new folder or add --force to replace it")
    return target


def check_file_target(target, *, force: bool = False, suffixes=()) -> Path:
    """`target` as a Path if a file may be written there, else OutputError saying why.

    Refused: a name ending in a path separator (a folder), an existing folder, a path under a
    file, a suffix not in `suffixes` (when given) and an existing file (unless `force`).
    """
    text = os.fspath(target)
    if str(text).endswith(("/", os.sep)):
        raise OutputError(f"{text}: names a folder (it ends with '/'); name the file to write")
    target = _path(target, "file")
    _check_parent(target)
    if suffixes and target.suffix.lower() not in suffixes:
        raise OutputError(f"{target}: expected a file name ending in {' or '.join(suffixes)}")
    if target.is_dir():
        raise OutputError(f"{target} is a folder; name the file to write")
    if (target.exists() or target.is_symlink()) and not force:
        raise OutputError(f"{target} exists; name a new file or add --force to replace it")
    return target


class Staged:
    """A temporary sibling `tmp` of `target`, renamed onto it by `commit()`, removed by `discard()`.

    Use it as a context manager (commit on success, discard on any exception), or keep it
    open for a long write and call `commit()`/`discard()` yourself.
    """

    def __init__(self, target: Path, folder: bool):
        self.target, self.folder = target, folder
        self.tmp = _sibling(target, _TMP)
        self._created = _make_parents(target.parent)
        try:
            _remove(self.tmp)  # a leftover of a killed process with our pid
            if folder:
                self.tmp.mkdir()
            else:
                self.tmp.touch()
        except OSError as exc:
            self._remove_parents()
            raise OutputError(f"{target}: cannot write in {target.parent} ({exc.strerror})") from None

    def commit(self) -> Path:
        """Rename the temporary sibling onto the target (replacing what is there); returns the target."""
        try:
            if self.folder:
                _replace_folder(self.tmp, self.target)
            else:
                os.replace(self.tmp, self.target)
        except OSError as exc:
            self.discard()
            raise OutputError(f"{self.target}: cannot put the result in place ({exc.strerror})") from None
        return self.target

    def discard(self) -> None:
        """Remove the temporary sibling and the parent folders made for it."""
        _remove(self.tmp)
        self._remove_parents()

    def _remove_parents(self) -> None:
        for folder in reversed(self._created):
            try:
                folder.rmdir()
            except OSError:
                break

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.discard()


def output_folder(target, *, force: bool = False, protect=()) -> Staged:
    """Stage a new folder at `target` (see `check_folder_target`); `with ... as tmp:` writes into tmp."""
    return Staged(check_folder_target(target, force=force, protect=protect), folder=True)


def output_file(target, *, force: bool = False, suffixes=()) -> Staged:
    """Stage a new file at `target` (see `check_file_target`); `with ... as tmp:` writes tmp."""
    return Staged(check_file_target(target, force=force, suffixes=suffixes), folder=False)


def write_text(target, text: str) -> Path:
    """Write the whole text file `target` (UTF-8) atomically, replacing what is there; returns the path.

    A reader sees the old file or the new one, never half of one; missing parent folders are made.
    """
    with output_file(target, force=True) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(target)


def _make_parents(folder: Path) -> list[Path]:
    """Create `folder` and its missing parents; returns those created, outermost first."""
    missing = []
    while not folder.exists():
        missing.append(folder)
        folder = folder.parent
    created: list[Path] = []
    for f in reversed(missing):
        try:
            f.mkdir()
        except OSError as exc:
            for c in reversed(created):
                c.rmdir()
            raise OutputError(f"cannot create the folder {f} ({exc.strerror})") from None
        created.append(f)
    return created


def _replace_folder(tmp: Path, target: Path) -> None:
    if not target.exists() and not target.is_symlink():
        os.rename(tmp, target)
        return
    if target.is_dir() and not target.is_symlink() and not any(target.iterdir()):
        os.rename(tmp, target)  # rename(2) replaces an empty folder
        return
    old = _sibling(target, _OLD)
    _remove(old)
    os.rename(target, old)
    try:
        os.rename(tmp, target)
    except OSError:
        os.rename(old, target)
        raise
    _remove(old)


def _remove(path: Path) -> None:
    if path.is_symlink() or path.is_file():
        path.unlink(missing_ok=True)
    elif path.is_dir():
        shutil.rmtree(path, ignore_errors=True)


__all__ = ["Staged", "check_file_target", "check_folder_target", "output_file", "output_folder", "write_text"]
