"""Atomic file writes: a temporary sibling, fsync, then a rename, so a reader never sees half a file; fsynced
appends, for files that can be rewritten whole from a checkpoint; and a fresh file for writers that open a path
themselves. None of them writes through a symlink planted at the path: the rename replaces the link itself, and
appends and fresh files open with O_NOFOLLOW."""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from crawler.errors import CrawlerError


def write_atomically(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Write via `write(file)` into a temporary sibling, fsync, then rename over `path`.

    If anything fails on the way, `path` keeps its previous content and the temporary file is removed; an
    OSError (a full disk, a read-only folder) becomes a `CrawlerError` that says so.
    """
    _check_target(path)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        temporary.unlink(missing_ok=True)  # left by a dead writer whose pid was ours, or planted
        with os.fdopen(_create_new(temporary), "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            temporary.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            kept = "; its last complete version is kept" if os.path.lexists(path) else ""
            raise CrawlerError(f"cannot write {path}: {exc.strerror or exc}{kept}") from None
        raise


def write_text_atomically(path: Path, text: str) -> None:
    write_atomically(path, lambda handle: handle.write(text.encode()))


def append_text(path: Path, text: str) -> None:
    """Append `text` to `path` and fsync. Not atomic: a crash can leave a partial last line, so whoever
    appends must be able to rewrite the file whole from elsewhere (metrics.csv: from the checkpoint)."""
    if not text:
        return
    _check_target(path)
    try:
        with os.fdopen(os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o644), "ab") as handle:
            handle.write(text.encode())
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        raise CrawlerError(f"cannot write {path}: {exc.strerror or exc}") from None


def fresh_file(path: Path) -> None:
    """Make `path` a new, empty regular file of ours, for a writer that opens it by name (rerun's file sink, a
    video encoder): whatever is there (a previous output, a planted symlink or hard link) is unlinked, never
    written through; a folder there is refused."""
    _check_target(path)
    try:
        if path.is_dir() and not path.is_symlink():
            raise IsADirectoryError(21, "it is a folder")
        path.unlink(missing_ok=True)
        os.close(_create_new(path))
    except OSError as exc:
        raise CrawlerError(f"cannot write {path}: {exc.strerror or exc}") from None


def _check_target(path: Path) -> None:
    """A `CrawlerError` if `path` is a device, FIFO or socket: a rename or an unlink would replace it (as root,
    /dev/full itself), and a write to it never lands in a file, so the output is refused before any work."""
    try:
        mode = os.lstat(path).st_mode
    except OSError:  # nothing there yet, or a folder we cannot look into: the write says so itself
        return
    if not (stat.S_ISREG(mode) or stat.S_ISLNK(mode) or stat.S_ISDIR(mode)):
        raise CrawlerError(f"cannot write {path}: it is a device, FIFO or socket, not a file; name a file")


def _create_new(path: Path) -> int:
    """A descriptor of `path` created now (O_EXCL: never an existing file, nor a symlink's target)."""
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
