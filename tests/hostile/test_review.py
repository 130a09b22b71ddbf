"""Found by review: more ways in."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from polling import wait_for

from hostile.commands import (
    QUICK,
    SMALL,
    assert_empty_or_absent,
    assert_no_traceback,
    assert_one_line_error,
    crawler,
    kill_group,
    start,
    stop,
    why,
)


def test_review_a_planted_lock_symlink_is_not_followed_exit2(run_copy: Path, tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data")
    (run_copy / ".lock").unlink(missing_ok=True)
    (run_copy / ".lock").symlink_to(victim)
    result = crawler("train", "--resume", run_copy, "--decisions", "300", "--quiet", "--no-record", cwd=tmp_path)
    assert_one_line_error(result, 2)
    assert victim.read_text() == "precious data"


def test_review_replay_bounds_and_its_output_folder_are_checked_first_exit2(run_copy: Path, tmp_path: Path) -> None:
    huge = crawler("replay", run_copy, "--decisions", "100000000", cwd=tmp_path, timeout=QUICK)
    assert_one_line_error(huge, 2)
    nowhere = crawler("replay", run_copy, "--output", tmp_path / "no" / "such" / "x.rrd", cwd=tmp_path, timeout=QUICK)
    assert "folder" in assert_one_line_error(nowhere, 2)


def test_review_compare_jobs_beyond_reason_exit2(tmp_path: Path) -> None:
    result = crawler(
        "compare", "--jobs", "100000", "--seeds", "8", "--agents", "rmax", "--decisions", "100", *SMALL,
        "--output-dir", tmp_path / "out", cwd=tmp_path, timeout=QUICK,
    )  # fmt: skip
    assert "--jobs" in assert_one_line_error(result, 2)
    assert_empty_or_absent(tmp_path / "out")


def test_review_a_config_that_disagrees_with_its_checkpoint_names_the_field_exit2(
    run_copy: Path, tmp_path: Path
) -> None:
    config = run_copy / "config.json"
    document = json.loads(config.read_text())
    document["run"]["env"]["arm_buckets"] = 6
    config.write_text(json.dumps(document))
    result = crawler("train", "--resume", run_copy, "--decisions", "400", "--quiet", cwd=tmp_path)
    assert "env.arm_buckets" in assert_one_line_error(result, 2)


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143)], ids=["sigterm-exit143"])
def test_review_a_signal_stops_a_serial_compare(tmp_path: Path, signum: int, code: int) -> None:
    output = tmp_path / "cmp"
    process = start(
        "compare", "--agents", "qlearning", "--seeds", "200", "--decisions", "300", "--jobs", "1", *SMALL,
        "--output-dir", output, cwd=tmp_path,
    )  # fmt: skip
    try:
        # The oracle, then a few seeds: each finished seed is a row of results.csv, after its header.
        table = output / "results.csv"
        wait_for(lambda: table.is_file() and len(table.read_text().splitlines()) >= 3, 120, "two seeds", process)
        result = stop(process, signum, 10, "compare --jobs 1")
    finally:
        kill_group(process)
    assert result.returncode == code, f"expected exit {code}: {why(result)}"
    assert_no_traceback(result)
