"""Hostile input to `crawler gait-search`: a damaged state file is refused in one line and left as it was; a
search stopped by a signal keeps every finished restart and resumes."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest

from hostile.commands import QUICK, assert_one_line_error, crawler, start, stop, why

SMALL_SEARCH = ["--restarts", "3", "--evaluations", "9", "--harmonics", "1"]
SHORT_WINDOWS = ["--warmup-seconds", "0.3", "--window-seconds", "0.3"]


@pytest.mark.parametrize(
    ("flag", "content", "message"),
    [
        ("--resume", '{"format": "crawler gait-search 1", "settings": {"seed": -1}, "restarts": []}', "is damaged"),
        ("--replay", "[1, 2", "is not valid JSON"),
    ],
)
def test_a_damaged_state_is_refused_in_one_line_and_kept(flag: str, content: str, message: str, tmp_path: Path) -> None:
    folder = tmp_path / "search"
    folder.mkdir()
    (folder / "gait_search.json").write_text(content)
    result = crawler("gait-search", flag, folder, cwd=tmp_path, timeout=QUICK)
    assert message in assert_one_line_error(result), why(result)
    assert (folder / "gait_search.json").read_text() == content
    assert sorted(p.name for p in folder.iterdir()) == ["gait_search.json"]


@pytest.mark.slow
def test_a_stopped_search_keeps_its_finished_restarts_and_resumes(tmp_path: Path) -> None:
    folder = tmp_path / "search"
    process = start("gait-search", *SMALL_SEARCH, *SHORT_WINDOWS, "--output", folder, cwd=tmp_path)
    state_file = folder / "gait_search.json"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # wait for the first restart to be saved
        if state_file.is_file() and json.loads(state_file.read_text())["restarts"]:
            break
        time.sleep(0.05)
    result = stop(process, signal.SIGINT, 30, "gait-search")
    assert result.returncode in (0, 130), why(result)  # a search that ended before the signal is fine too
    if result.returncode == 130:
        assert_one_line_error(result, 130)
        assert f"--resume {folder}" in result.stderr
    resumed = crawler("gait-search", "--resume", folder, cwd=tmp_path)
    assert resumed.returncode == 0, why(resumed)
    state = json.loads(state_file.read_text())
    assert len(state["restarts"]) == 3 and "result" in state
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("flag", ["--output", "--resume", "--replay"])
def test_a_folder_name_over_255_bytes_is_one_line(flag: str, tmp_path: Path) -> None:
    result = crawler("gait-search", flag, tmp_path / ("a" * 300), cwd=tmp_path, timeout=QUICK)
    assert "at most 255" in assert_one_line_error(result), why(result)


def test_a_bad_angle_range_leaves_no_folder_behind(tmp_path: Path) -> None:
    folder = tmp_path / "search"
    result = crawler("gait-search", "--arm-range=40,-40", "--output", folder, cwd=tmp_path, timeout=QUICK)
    assert_one_line_error(result)
    assert not folder.exists() and not (tmp_path / "logs").exists()
