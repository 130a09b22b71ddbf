"""Waiting for another process: poll for what the tests and the docs scripts wait for (a line printed, a file
written, a checkpoint's decision, a worker busy) instead of sleeping a fixed time, which is too long on a quiet
machine and too short on a loaded one. Here in docs/, beside the scripts that use it; the tests import it too.
"""

from __future__ import annotations

import os
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO

POLL_SECONDS = 0.05


def wait_for(
    condition: Callable[[], object],
    seconds: float,
    what: str,
    process: subprocess.Popen | None = None,
    every: float = POLL_SECONDS,
) -> None:
    """Return as soon as `condition()` is true (asked every `every` seconds); raise an AssertionError (a failed
    test) after `seconds`, or as soon as `process` (the one that should make it true) has exited, with its last
    stderr line. The caller ends the process."""
    deadline = time.monotonic() + seconds
    while not condition():
        if process is not None and process.poll() is not None:
            raise AssertionError(
                f"exited {process.returncode} before {what}; last stderr line: {_last_stderr_line(process)!r}"
            )
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not happen within {seconds} s")
        time.sleep(every)


def _last_stderr_line(process: subprocess.Popen) -> str:
    if process.stderr is None or process.stderr.closed:
        return ""
    try:
        text = process.stderr.read()
    except (OSError, ValueError):
        return ""
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    lines = [line for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else ""


class PrintedLines:
    """The lines a process prints on one pipe, read by a thread as they come (a text pipe's buffer hides them
    from select()), so a test can wait for one and still see them all at the end."""

    def __init__(self, pipe: IO[str]) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(pipe,), daemon=True)
        self._thread.start()

    def _read(self, pipe: IO[str]) -> None:
        for line in pipe:
            self.lines.append(line)

    def first_with(self, text: str) -> str | None:
        return next((line for line in list(self.lines) if text in line), None)

    def text(self, seconds: float = 10) -> str:
        """Everything printed, once the pipe has closed (the process has exited) or after `seconds`."""
        self._thread.join(seconds)
        return "".join(self.lines)


def cpu_seconds(pid: int) -> float:
    """User and system CPU time process `pid` has used so far (0 once it is gone): how far a worker has got."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def waits_for_lock(lock_file: Path) -> bool:
    """Some process is blocked in flock() on `lock_file` (Linux's /proc/locks marks a waiter with "->")."""
    inode = f":{lock_file.stat().st_ino} "
    return any("->" in line and inode in line for line in Path("/proc/locks").read_text().splitlines())


def descendants(pid: int) -> dict[int, str]:
    """Every live process below `pid` (children, grandchildren, ...), by pid -> command line."""
    parents: dict[int, int] = {}
    commands: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError):
            continue
        if fields[0] != "Z":
            parents[int(entry.name)], commands[int(entry.name)] = int(fields[1]), command
    found: dict[int, str] = {}
    frontier = [pid]
    while frontier:
        parent = frontier.pop()
        for child, its_parent in parents.items():
            if its_parent == parent and child not in found:
                found[child] = commands[child]
                frontier.append(child)
    return found
