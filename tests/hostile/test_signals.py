"""E. SIGINT / SIGTERM while the command is deep in one long call."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from polling import cpu_seconds, wait_for

from hostile.commands import (
    SMALL,
    TIMEOUT,
    assert_no_traceback,
    assert_one_line_error,
    checkpoint_file,
    crawler,
    kill_group,
    start,
    stop,
    why,
)


def _processes() -> Iterator[tuple[int, str, int, str]]:
    """(pid, state, process group, command line) of every process we can see."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        yield int(entry.name), fields[0], int(fields[2]), cmdline


def _group_members_by_pid(pgid: int, needle: str) -> list[tuple[int, str]]:
    """(pid, command line) of live processes in process group `pgid`, or whose command line holds `needle`."""
    return [
        (pid, cmdline)
        for pid, state, group, cmdline in _processes()
        if state != "Z" and pid != os.getpid() and (group == pgid or needle in cmdline)
    ]


def _group_members(pgid: int, needle: str) -> list[str]:
    """Live processes in process group `pgid`, or whose command line holds `needle`."""
    return [f"{pid}: {cmdline[:120]}" for pid, cmdline in _group_members_by_pid(pgid, needle)]


def _workers_training(pgid: int, needle: str) -> bool:
    """Two processes besides the command itself (and multiprocessing's idle resource tracker), each 1.5 s of CPU
    in: the workers, past their imports (about 0.5 s)."""
    members = [pid for pid, _ in _group_members_by_pid(pgid, needle) if pid != pgid]
    return sum(cpu_seconds(pid) >= 1.5 for pid in members) >= 2


SIGNAL_IDS = ["sigint-exit130", "sigterm-exit143"]


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=SIGNAL_IDS)
def test_e_signal_during_a_long_evaluation_stops_within_10s(tmp_path: Path, signum: int, code: int) -> None:
    run = tmp_path / "run"
    process = start(
        "train", "--eval-decisions", "1000000", "--eval-interval", "50", "--decisions", "100", "--no-regret",
        "--quiet", *SMALL, "--run-dir", run, cwd=tmp_path,
    )  # fmt: skip
    try:
        wait_for(checkpoint_file(run).exists, TIMEOUT, "the first checkpoint", process)
        # Decision 50 is reached in well under 0.1 s of CPU: a second more is spent inside the evaluation.
        at_first_checkpoint = cpu_seconds(process.pid)
        wait_for(lambda: cpu_seconds(process.pid) > at_first_checkpoint + 1.0, TIMEOUT, "the evaluation", process)
        result = stop(process, signum, 10, "train")
    finally:
        kill_group(process)
    assert result.returncode == code, f"expected exit {code}: {why(result)}"
    assert_no_traceback(result)  # the stop summary (how to resume) goes to stderr and may be longer
    replayed = crawler("replay", run, "--decisions", "5", cwd=tmp_path)
    assert replayed.returncode == 0, f"replay of the stopped run: {why(replayed)}"


def test_e_sigint_during_the_oracle_walk_exit130(tmp_path: Path) -> None:
    process = start("optimal", "--walk-decisions", "5000000", *SMALL, "--no-cache", cwd=tmp_path)
    try:
        # Imports and the model take about 1 s of CPU; the walk of 5,000,000 decisions takes minutes.
        wait_for(lambda: cpu_seconds(process.pid) > 2.5, TIMEOUT, "the oracle's walk", process)
        assert process.poll() is None, f"exited {process.returncode} before the signal"
        result = stop(process, signal.SIGINT, 10, "optimal")
    finally:
        kill_group(process)
    assert_one_line_error(result, 130)


@pytest.mark.slow
def test_e_sigterm_to_compare_leaves_no_workers_exit143(tmp_path: Path) -> None:
    output = tmp_path / f"cmp-{os.getpid()}-{time.monotonic_ns()}"
    process = start(
        "compare", "--agents", "qlearning", "--seeds", "2", "--decisions", "100000", "--jobs", "2", *SMALL,
        "--output-dir", output, cwd=tmp_path,
    )  # fmt: skip
    try:
        # The oracle is solved first (seconds); then the workers start: wait for them, then let them train.
        wait_for(lambda: _workers_training(process.pid, output.name), 90, "the compare workers training", process)
        result = stop(process, signal.SIGTERM, 15, "compare")
        deadline = time.monotonic() + 5
        while _group_members(process.pid, output.name) and time.monotonic() < deadline:
            time.sleep(0.1)
        leftovers = _group_members(process.pid, output.name)
    finally:
        kill_group(process)
    assert result.returncode in (143, 130), f"expected exit 143 (or 130): {why(result)}"
    assert_no_traceback(result)
    assert not leftovers, f"worker processes left running: {leftovers}"
