"""The third adversarial round's breaks (issue 34), one case or more each, by class: writers whose bytes do not
land, real-number bounds, stored figures that contradict what they imply, and flags with no effect."""

from __future__ import annotations

import json
import shutil
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hostile.commands import (
    QUICK,
    RUN_COMMANDS,
    TRAIN_QUIET,
    assert_one_line_error,
    checkpoint_file,
    crawler,
    rewrite_checkpoint,
    why,
)

FULL = Path("/dev/full")  # every write fails with ENOSPC: a full device


def _assert_full_is_a_device() -> None:
    """As root, a writer that unlinks its target before writing replaced /dev/full with a regular file."""
    assert stat.S_ISCHR(FULL.lstat().st_mode), "/dev/full is no longer a device"


# --- writers: a full device is one line and exit 2, and the device stays a device ---


@pytest.mark.skipif(not FULL.exists(), reason="needs /dev/full")
@pytest.mark.parametrize("flag", ["--output", "--video"])
def test_a_replay_to_a_full_device_is_one_line(flag: str, run_copy: Path, tmp_path: Path) -> None:
    result = crawler("replay", run_copy, "--decisions", "5", flag, FULL, cwd=tmp_path, timeout=QUICK)
    assert "/dev/full" in assert_one_line_error(result), why(result)
    _assert_full_is_a_device()


@pytest.mark.skipif(not FULL.exists(), reason="needs /dev/full")
@pytest.mark.parametrize("json", [False, True], ids=["report", "json"])
def test_a_report_printed_to_a_full_device_is_one_line(json: bool, tmp_path: Path) -> None:
    with FULL.open("w") as stdout:
        result = crawler("optimal", "--robot", "classic", *(["--json"] if json else []), cwd=tmp_path, stdout=stdout)
    assert "No space left" in assert_one_line_error(result), why(result)


# --- real-number bounds: a positive hyperparameter too small for finite arithmetic is refused up front ---


@pytest.mark.parametrize(
    ("agent", "flag", "value"),
    [
        ("linucb", "--ridge", "1e-320"),  # was a `ValueError: high <= 0` traceback in learners/base.py `_argmax`
        ("lspi", "--ridge", "5e-324"),
        ("rmax", "--reward-bound", "1e-300"),
        ("approx", "--alpha", "1e-320"),
        ("qlearning", "--epsilon-decay-decisions", "1e-320"),
    ],
)
def test_a_subnormal_positive_hyperparameter_is_one_line(agent: str, flag: str, value: str, tmp_path: Path) -> None:
    args = ["train", "--agent", agent, flag, value, *TRAIN_QUIET, "--decisions", "100", "--run-dir", tmp_path / "r"]
    line = assert_one_line_error(crawler(*args, cwd=tmp_path, timeout=QUICK))
    assert f"{flag[2:].replace('-', '_')} must be in [1e-12" in line, line


# --- checkpoint contents that contradict themselves ---


@pytest.fixture(scope="module")
def linucb_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small finished linucb run, never changed."""
    root = tmp_path_factory.mktemp("linucb")
    args = ["train", "--agent", "linucb", "--decisions", "200", "--eval-interval", "100", *TRAIN_QUIET]
    result = crawler(*args, "--run-dir", root / "run", cwd=root)
    assert result.returncode == 0, why(result)
    return root / "run"


def _negated(inverse: np.ndarray) -> np.ndarray:
    return -inverse  # symmetric, negative definite: every width NaN


def _lopsided(inverse: np.ndarray) -> np.ndarray:
    inverse = inverse.copy()
    inverse[0, 1] += 1.0
    return inverse


def _indefinite(inverse: np.ndarray) -> np.ndarray:
    inverse = inverse.copy()
    inverse[0, 0] = -1.0  # symmetric still, one negative variance
    return inverse


@pytest.mark.parametrize("command", list(RUN_COMMANDS))
@pytest.mark.parametrize("damage", [_negated, _lopsided, _indefinite], ids=["negated", "lopsided", "indefinite"])
def test_a_linucb_inverse_gram_that_is_not_positive_definite_is_refused(
    linucb_run: Path, tmp_path: Path, damage: Callable[[np.ndarray], np.ndarray], command: str
) -> None:
    run = tmp_path / "run"
    shutil.copytree(linucb_run, run)

    def change(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        arrays["agent.inverse_gram"] = damage(arrays["agent.inverse_gram"])

    rewrite_checkpoint(checkpoint_file(run), change)
    before = checkpoint_file(run).read_bytes()
    line = assert_one_line_error(crawler(*RUN_COMMANDS[command](run), cwd=tmp_path, timeout=QUICK))
    assert "inverse_gram" in line, line
    assert checkpoint_file(run).read_bytes() == before


# --- a stored figure checked against what it implies: the cache's yardstick against its own certificate ---


@pytest.mark.parametrize("factor", [10.0, -1.0], ids=["times-10", "negative"])
def test_a_cached_yardstick_that_its_certificate_contradicts_is_solved_again(factor: float, tmp_path: Path) -> None:
    """`crawler optimal` on the classic robot (solved exactly in a second) with its cache entry's yardstick lying:
    one warning naming the file, then the true 3.466 px; before, it printed -3.47 px (or 34.66) per decision."""
    cache = tmp_path / "cache"
    env = {"CRAWLER_CACHE_DIR": str(cache)}
    assert crawler("optimal", "--robot", "classic", cwd=tmp_path, env_extra=env).returncode == 0
    (entry,) = cache.glob("oracle-*.json")
    document = json.loads(entry.read_text())
    document["yardstick"] *= factor
    entry.write_text(json.dumps(document))
    result = crawler("optimal", "--robot", "classic", cwd=tmp_path, env_extra=env)
    assert result.returncode == 0, why(result)
    warnings = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(warnings) == 1 and str(entry) in warnings[0] and "solving it again" in warnings[0], result.stderr
    assert "3.466 px per decision" in result.stdout, result.stdout
    assert json.loads(entry.read_text())["yardstick"] == pytest.approx(3.4659, abs=1e-4)


@pytest.mark.parametrize("command", list(RUN_COMMANDS))
@pytest.mark.parametrize("speed", [-0.00705, 50.0], ids=["negative", "50-m-per-decision"])
def test_a_checkpoint_optimal_speed_that_is_no_yardstick_is_refused(
    speed: float, command: str, run_copy: Path, tmp_path: Path
) -> None:
    rewrite_checkpoint(checkpoint_file(run_copy), lambda arrays, meta: meta.update(optimal_speed=speed))
    before = checkpoint_file(run_copy).read_bytes()
    line = assert_one_line_error(crawler(*RUN_COMMANDS[command](run_copy), cwd=tmp_path, timeout=QUICK))
    assert "optimal_speed" in line and "no yardstick" in line, line
    assert checkpoint_file(run_copy).read_bytes() == before
