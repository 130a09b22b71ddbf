"""Running `crawler ...` as a user would (a subprocess in a process group of its own, with a timeout), the
assertions every hostile case makes of its result, and reading a run folder's checkpoint."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
import pytest

SMALL = ["--arm-buckets", "5", "--hand-buckets", "7"]
TIMEOUT = 60  # seconds any one command may take; a hang fails the case instead of blocking CI
QUICK = 30  # seconds for a command that must refuse its input up front
BASE_DECISIONS = 200
RERUN = Path(sys.executable).parent / "rerun"
TRAIN_QUIET = ["--no-regret", "--no-record", "--quiet", *SMALL]


# --- running the command ---


def _env(env_extra: dict[str, str] | None) -> dict[str, str]:
    env = dict(os.environ)
    env["MUJOCO_GL"] = "egl"  # CRAWLER_CACHE_DIR: the session's cache (tests/conftest.py), shared by every worker
    env.update(env_extra or {})
    return env


def start(
    *args: object,
    cwd: Path,
    env_extra: dict[str, str] | None = None,
    preexec_fn: Callable[[], None] | None = None,
    stdout: IO[str] | int = subprocess.PIPE,
) -> subprocess.Popen:
    """The command, in a process group of its own (so a hang can be ended with all its workers); `stdout` another
    file than a pipe (a full device)."""
    return subprocess.Popen(
        [sys.executable, "-m", "crawler.cli", *(str(a) for a in args)],
        cwd=cwd,
        env=_env(env_extra),
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        encoding="utf-8",
        errors="replace",
        preexec_fn=preexec_fn,
        start_new_session=True,
    )


def kill_group(process: subprocess.Popen) -> None:
    """End the process we started and everything in its process group."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(process.pid, signal.SIGKILL)


def finish(process: subprocess.Popen, timeout: float, what: str) -> subprocess.CompletedProcess:
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        kill_group(process)
        out, err = process.communicate()
        pytest.fail(f"{what}: no exit within {timeout} s; last stderr line: {last_line(err)!r}")
    except BaseException:
        kill_group(process)
        raise
    return subprocess.CompletedProcess(process.args, process.returncode, out, err)


def crawler(
    *args: object,
    cwd: Path,
    timeout: float = TIMEOUT,
    env_extra: dict[str, str] | None = None,
    preexec_fn: Callable[[], None] | None = None,
    stdout: IO[str] | int = subprocess.PIPE,
) -> subprocess.CompletedProcess:
    """Run `crawler ARGS` as a user would (a subprocess) and wait for it, at most `timeout` seconds."""
    process = start(*args, cwd=cwd, env_extra=env_extra, preexec_fn=preexec_fn, stdout=stdout)
    return finish(process, timeout, f"crawler {' '.join(str(a) for a in args)}")


def made_once(factory: pytest.TempPathFactory, name: str, *args: object, into: str) -> Path:
    """The folder `crawler ARGS INTO FOLDER` writes, in a fresh temporary root (a module fixture's run, search or
    study, never changed); the command must succeed."""
    root = factory.mktemp(name)
    result = crawler(*args, into, root / name, cwd=root, timeout=3 * TIMEOUT)
    assert result.returncode == 0, why(result)
    return root / name


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


def last_line(text: str) -> str:
    lines = _lines(text)
    return lines[-1] if lines else ""


def why(result: subprocess.CompletedProcess) -> str:
    return f"exit {result.returncode}; last stderr line: {last_line(result.stderr)!r}\n--- stderr ---\n{result.stderr}"


def assert_one_line_error(result: subprocess.CompletedProcess, code: int = 2) -> str:
    """Exit `code`, at most 3 non-empty stderr lines, no traceback; returns the last stderr line."""
    assert result.returncode == code, f"expected exit {code}: {why(result)}"
    assert "Traceback" not in result.stderr, f"traceback: {why(result)}"
    lines = _lines(result.stderr)
    assert len(lines) <= 3, f"{len(lines)} stderr lines (at most 3): {why(result)}"
    return lines[-1] if lines else ""


def assert_no_traceback(result: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in result.stderr, f"traceback: {why(result)}"


def checkpoint_file(run: Path) -> Path:
    return run / "checkpoint.npz"


def load_checkpoint(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    return arrays, json.loads(str(arrays.pop("meta")))


def assert_empty_or_absent(path: Path) -> None:
    assert not path.exists() or (path.is_dir() and not any(path.iterdir())), (
        f"{path} was left behind: {sorted(p.name for p in path.iterdir()) if path.is_dir() else 'a file'}"
    )


def temporary_files(run: Path) -> list[str]:
    return sorted(p.name for p in run.iterdir() if p.name.endswith(".tmp"))


def stop(process: subprocess.Popen, signum: int, within: float, what: str) -> subprocess.CompletedProcess:
    process.send_signal(signum)
    return finish(process, within, f"{what} after {signal.Signals(signum).name}")


def rewrite_checkpoint(path: Path, change: Callable[[dict[str, np.ndarray], dict[str, Any]], Any]) -> None:
    """np.load the checkpoint, let `change` edit arrays and meta (or return the meta text), np.savez it back."""
    arrays, meta = load_checkpoint(path)
    text = change(arrays, meta)
    arrays["meta"] = np.array(text if isinstance(text, str) else json.dumps(meta))
    np.savez(path, **arrays)


# The two commands that read a run folder's checkpoint, each given the folder.
RUN_COMMANDS: dict[str, Callable[[Path], list[object]]] = {
    "train-resume": lambda run: ["train", "--resume", run, "--decisions", "400", "--quiet"],
    "replay": lambda run: ["replay", run, "--decisions", "5"],
}
