"""The third adversarial round's breaks (issue 34), one case or more each, by class: writers whose bytes do not
land, real-number bounds, stored figures that contradict what they imply, and flags with no effect."""

from __future__ import annotations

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
