"""Shared by the tests of training and of recordings: start the `crawler` command as a user does, and count what a
recording holds per entity."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from rerun.chunk import RrdReader


def crawler_process(*args: str, cwd: Path) -> subprocess.Popen:
    """`crawler ARGS` in a child process, its output captured as text."""
    return subprocess.Popen(
        [sys.executable, "-m", "crawler.cli", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def rows_by_entity(path: Path) -> dict[str, int]:
    """Rows per entity path in the recording at `path`; a series' static row (its line's name) is not counted."""
    rows: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream():
        if chunk.timeline_names or not str(chunk.entity_path).startswith("/metrics/"):
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows
