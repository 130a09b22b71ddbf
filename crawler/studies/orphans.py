"""Processes a study starts die with it, even when it is killed with no chance to clean up (kill -9, the OOM
killer): the local pool's workers ask the kernel for a parent-death signal (a thread that watches the parent is
the fallback), and a local Ray's processes are stopped by a small watchdog process (`RayWatchdog`) that waits for
the study's death. Run as a script, this file is that watchdog: it imports nothing of the package, only psutil
(which Ray itself needs).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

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
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # no libc, or no prctl in it
        return False


def _end_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_SECONDS)
    os._exit(1)
