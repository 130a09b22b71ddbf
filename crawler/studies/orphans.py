"""Processes a study starts die with it, even when it is killed with no chance to clean up (kill -9, the OOM
killer): the local pool's workers ask the kernel for a parent-death signal (a thread that watches the parent is
the fallback), and a local Ray's processes are stopped by a small watchdog process (`RayWatchdog`) that waits for
the study's death. Run as a script, this file is that watchdog: it imports nothing of the package, only psutil
(declared by the ray extra).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import IO

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
WATCH_SECONDS = 0.5  # how often the fallback thread asks whether the parent is still there


def die_with_parent(parent: int) -> None:
    """Make this process (a pool worker) end when process `parent` does: the kernel's parent-death signal on
    Linux, else a thread that polls the parent. A worker whose parent died before it got here ends at once."""
    if not _ask_kernel_for_death_signal():
        threading.Thread(target=_end_when_orphaned, args=(parent,), daemon=True, name="parent-watch").start()
    if os.getppid() != parent:  # already orphaned, before the kernel could be asked
        os._exit(1)


def _ask_kernel_for_death_signal() -> bool:
    """SIGKILL this process when its parent dies (Linux's prctl). The signal follows the thread that started the
    process, which here is the one that submits the cells and waits for all of them."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # no libc, or no prctl in it
        return False


def _end_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_SECONDS)
    os._exit(1)


class RayWatchdog:
    """A process that outlives this one to stop the local Ray it starts: it waits for its stdin to close (this
    process has ended, however), then kills every process of the Ray sessions it was told of. A session it was
    not told of yet (this process died inside `ray.init`) is found by name: Ray names a session's folder after
    the pid of the process that started it.

    Arguments:
        ray_temp_dir: the folder where Ray keeps its sessions (its default: /tmp/ray, or $RAY_TMPDIR/ray).
    """

    def __init__(self, ray_temp_dir: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-I", __file__, str(os.getpid()), str(ray_temp_dir)],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # so a Ctrl-C or a kill of our process group leaves it to clean up
        )
        assert self.process.stdin is not None  # stdin=PIPE
        self.stdin: IO[bytes] = self.process.stdin

    def watch(self, session_dir: str) -> None:
        """The session `ray.init` started: its processes are the ones to stop."""
        with contextlib.suppress(OSError):
            self.stdin.write(f"{session_dir}\n".encode())
            self.stdin.flush()

    def close(self) -> None:
        """Ray has been shut down: the watchdog stops whatever of it is left, and exits."""
        with contextlib.suppress(OSError):
            self.stdin.close()


def _stop_sessions(parent: int, ray_temp_dir: Path, began: float, told: list[str]) -> None:
    # Lazy: psutil loads only when a local Ray session is to be stopped (the ray extra's)
    import psutil

    sessions = told or [
        str(folder)
        for folder in ray_temp_dir.glob(f"session_*_{parent}")
        if folder.is_dir() and folder.stat().st_mtime >= began - 1  # not an older process's, with the same pid
    ]
    if not sessions:
        return
    doomed = []
    for process in psutil.process_iter():
        if process.pid in (os.getpid(), parent):  # the parent, after a normal end, has Ray's driver logs open
            continue
        with contextlib.suppress(psutil.Error):
            paths = process.cmdline() + [opened.path for opened in process.open_files()]
            if any(_inside(path, session) for session in sessions for path in paths):
                doomed.append(process)
    for process in doomed:
        with contextlib.suppress(psutil.Error):
            process.kill()


def _inside(text: str, session: str) -> bool:
    """`text` (an argument, such as --session-dir=..., or an open file) names `session` or a file inside it."""
    return text.endswith(session) or f"{session}{os.sep}" in text


def _watchdog_main(parent: int, ray_temp_dir: Path) -> None:
    began = time.time()
    for stop_signal in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(stop_signal, signal.SIG_IGN)  # it ends when its parent has, after cleaning up
    told = [line.strip() for line in sys.stdin if line.strip()]  # until the parent closes it, or dies
    _stop_sessions(parent, ray_temp_dir, began, told)


if __name__ == "__main__":
    _watchdog_main(int(sys.argv[1]), Path(sys.argv[2]))
