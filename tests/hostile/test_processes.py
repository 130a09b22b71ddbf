"""J. Processes a study starts never outlive it: a kill -9 of a sweep leaves no pool worker (nor, where the sweep
started a local Ray, any Ray process), and a Ray address that does not speak Ray's protocol is refused in one
line within 5 s."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from polling import cpu_seconds, descendants, wait_for

from hostile.commands import TIMEOUT, kill_group, start


def _alive(pid: int) -> bool:
    """Not gone and not a zombie (a zombie has ended; only its exit status waits for its new parent)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _sweep(tmp_path: Path, *extra: object) -> list[object]:
    """A sweep of two cells that each train for minutes, on the classic robot (its yardstick takes a second, the
    physics robot's tens of seconds on a loaded machine)."""
    return [
        "sweep", "--robot", "classic", "--grid", "agent=qlearning", "--seeds", "2", "--decisions", "10000000",
        "--eval-interval", "10000", "--output-dir", tmp_path / "sweep", *extra,
    ]  # fmt: skip


def _kill_parent_and_wait(process: object, seconds: float) -> list[str]:
    """kill -9 the command; the processes below it that are still alive `seconds` later."""
    below = descendants(process.pid)  # type: ignore[attr-defined]
    os.kill(process.pid, signal.SIGKILL)  # type: ignore[attr-defined]
    process.wait(TIMEOUT)  # type: ignore[attr-defined]
    deadline = time.monotonic() + seconds
    while any(_alive(pid) for pid in below) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [f"{pid}: {command[:120]}" for pid, command in below.items() if _alive(pid)]


@pytest.mark.slow  # 5-12 s: the sweep's imports and yardstick, then two workers' imports, on 2 loaded cores
def test_j_kill_9_of_a_sweep_leaves_no_pool_worker(tmp_path: Path) -> None:
    process = start(*_sweep(tmp_path, "--jobs", "2"), cwd=tmp_path)
    try:
        # The workers are spawned after the yardstick: wait until two of them are past their imports, in a cell.
        def two_workers_busy() -> bool:
            return sum(cpu_seconds(pid) >= 0.8 for pid in descendants(process.pid)) >= 2

        wait_for(two_workers_busy, TIMEOUT, "two pool workers in their cells", process)
        survivors = _kill_parent_and_wait(process, 5)
    finally:
        kill_group(process)
    assert not survivors, f"left running after kill -9 of the sweep: {survivors}"
