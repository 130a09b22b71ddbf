"""Sizes the project refuses before allocating or running: one place, derived from this machine's memory.

A run keeps its per-decision history in chunks (`crawler.runs.history.HISTORY_CHUNK`), but at the shortest
evaluation interval (1) it keeps an evaluation row for every decision, and a study's curves hold them all:
48 bytes a decision is the budget, so the decision limit is what that fits in a quarter of physical memory,
capped at 10⁹ (about a week of training at 1,500 decisions per second). Tables and models are refused when
they would need more than a quarter of memory.
"""

from __future__ import annotations

import os
from pathlib import Path

from crawler.errors import CrawlerError

HISTORY_BYTES_PER_DECISION = 48  # one float64 reward and five float64 joint positions
MAX_BUCKETS = 1000  # per joint: finer than a tenth of a degree over the arm's range is not a crawler
MAX_SEEDS = 100_000  # per configuration of a study: each is a training run, and the seed lists are built up front
# A sweep's grid, counted from its axes' lengths before anything is expanded: its configurations are built and
# checked up front (0.2-2 ms each: 20,000 take up to 40 s), and its cells (configurations × seeds, each a training
# run) listed with their table keys (about 1 kB and 0.1 ms each: 200,000 take 200 MB and 20 s before the first runs).
MAX_SWEEP_CONFIGURATIONS = 20_000
MAX_SWEEP_CELLS = 200_000


def physical_memory() -> int:
    """Bytes of physical memory (8 GiB if the system does not say)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def memory_budget() -> int:
    """Bytes one process may plan to allocate: a quarter of physical memory."""
    return physical_memory() // 4


MAX_DECISIONS = min(10**9, memory_budget() // HISTORY_BYTES_PER_DECISION)


def check_decisions(name: str, value: int) -> int:
    """`value` if it is at most `MAX_DECISIONS`, else a `CrawlerError` that says why."""
    if value > MAX_DECISIONS:
        raise CrawlerError(
            f"{name} = {value:,} is above the limit of {MAX_DECISIONS:,} decisions "
            f"({HISTORY_BYTES_PER_DECISION} bytes of history each must fit in a quarter of this machine's memory)"
        )
    return value


def check_allocation(what: str, nbytes: float) -> None:
    """Refuse an allocation of `nbytes` above the memory budget, saying how much it would need."""
    if nbytes > memory_budget():
        raise CrawlerError(
            f"{what} would need {nbytes / 2**30:,.1f} GiB, more than the {memory_budget() / 2**30:,.1f} GiB "
            "allowed (a quarter of this machine's memory); use fewer buckets"
        )


NAME_MAX = 255  # bytes of one file or folder name on Linux file systems (ext4, xfs, btrfs, tmpfs)
PATH_MAX = 4096  # bytes of a whole path the kernel takes


def check_path(path: Path, what: str = "path") -> Path:
    """`path` if the system can name it, else a `CrawlerError` (not ENAMETOOLONG tracebacks from pathlib's
    `exists()` or `is_dir()`, which pass that error on)."""
    shown = str(path) if len(str(path)) <= 60 else f"{str(path)[:60]}…"
    longest = max((len(os.fsencode(part)) for part in path.parts), default=0)
    if longest > NAME_MAX:
        raise CrawlerError(
            f"{what} {shown} has a name of {longest:,} bytes; a file or folder name takes at most {NAME_MAX}"
        )
    if len(os.fsencode(str(path))) >= PATH_MAX:
        raise CrawlerError(
            f"{what} {shown} is {len(os.fsencode(str(path))):,} bytes long; a path takes under {PATH_MAX}"
        )
    return path
