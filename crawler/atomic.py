"""Atomic file writes: a temporary sibling, fsync, then a rename, so a reader never sees half a file; and
fsynced appends, for files that can be rewritten whole from a checkpoint."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from crawler.errors import CrawlerError


def write_atomically(path: Path, write: Callable[[BinaryIO], None]) -> None:
    """Write via `write(file)` into a temporary sibling, fsync, then rename over `path`.

    If anything fails on the way, `path` keeps its previous content and the temporary file is removed; an
    OSError (a full disk, a read-only folder) becomes a `CrawlerError` that says so.
    """
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(temporary, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            temporary.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise CrawlerError(
                f"cannot write {path}: {exc.strerror or exc}; its last complete version is kept"
            ) from None
        raise


def write_text_atomically(path: Path, text: str) -> None:
    write_atomically(path, lambda handle: handle.write(text.encode()))


def append_text(path: Path, text: str) -> None:
    """Append `text` to `path` and fsync. Not atomic: a crash can leave a partial last line, so whoever
    appends must be able to rewrite the file whole from elsewhere (metrics.csv: from the checkpoint)."""
    if not text:
        return
    try:
        with open(path, "ab") as handle:
            handle.write(text.encode())
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        raise CrawlerError(f"cannot write {path}: {exc.strerror or exc}") from None
