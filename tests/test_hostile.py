"""Hostile input, full disks and racing writers: the `crawler` command as a subprocess, fed what it should refuse.

Every case runs `python -m crawler.cli ...` (MUJOCO_GL=egl, CRAWLER_CACHE_DIR in a folder of this module's own)
with a timeout, and expects exit code 2 (130 / 143 when it was sent SIGINT / SIGTERM, 0 where the case says so),
at most 3 non-empty lines on stderr, never a "Traceback", and a run folder's previous checkpoint byte-identical.
One small base run is trained per module; a case that changes a run folder works on a copy of it.

The 169 cases, by section (what is hostile):

- A (46) checkpoint metadata and arrays that lie: 23 rewritten checkpoints × (`train --resume`, `replay`), 7 of
  them values that pass the schema (NaN counters, 1e308 values, negative or overflowing counts, no legal action,
  a 1e100 RNG state, 100k-deep JSON), 3 a history chunk that does not fit (an unaligned or negative start, a
  NaN sum).
- B (34) config.json that lies: 12 documents under `train --resume`, 8 of them also under `replay`, and 14
  damaged files given to `train --config` (a lying `effective` among them).
- C (10) sizes that cannot be allocated or run: decisions, eval warm-up / decisions, walk length, bucket counts,
  a 2.5e11-step decision, 1e12 demo cycles.
- D (4) hyperparameters whose products overflow float64.
- E (4) SIGINT / SIGTERM while the process is deep in one long call (an evaluation, the oracle's walk, workers).
- F (26) broken or stiff MJCF models (13 files, a 1e-9 s timestep and a 200,000-fold replicate among them) ×
  (`train`, `bench`).
- G (12) a read-only run folder, a file-size limit (a full disk) on checkpoint / recording / video writes, a
  damaged oracle cache (7 kinds, must re-solve: exit 0), an orphan temporary checkpoint (exit 0, removed).
- H (8) two writers on one run folder: 5 races of two new runs, 3 races of two resumes; one wins, one exits 2.
- I (8) empty strings for names and paths, and an existing system folder as an output folder.
- J (12) `transfer` of what is no run (no folder, no config.json, a junk checkpoint, a study without finished
  cells), scales that are no positive numbers or no list, and output folders it cannot make.
- review (5) found by a reviewer: a planted `.lock` symlink, replay bounds and output folder, `--jobs 100000`,
  a config that disagrees with its checkpoint, SIGTERM to a serial compare.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from crawler.envs import default_xml_file
from crawler.runs.loop import METRIC_COLUMNS

SMALL = ["--arm-buckets", "5", "--hand-buckets", "7"]
TIMEOUT = 60  # seconds any one command may take; a hang fails the case instead of blocking CI
QUICK = 30  # seconds for a command that must refuse its input up front
BASE_DECISIONS = 200
RERUN = Path(sys.executable).parent / "rerun"

# The oracle cache of this module's commands (tests/conftest.py gives the session one; this keeps ours apart).
_cache: dict[str, Path] = {}


@pytest.fixture(scope="module", autouse=True)
def _module_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    _cache["dir"] = tmp_path_factory.mktemp("crawler-cache")
    yield
    shutil.rmtree(_cache.pop("dir"), ignore_errors=True)


# --- running the command ---


def _env(env_extra: dict[str, str] | None) -> dict[str, str]:
    env = dict(os.environ)
    env.update({"MUJOCO_GL": "egl", "CRAWLER_CACHE_DIR": str(_cache["dir"])})
    env.update(env_extra or {})
    return env


def _start(
    *args: object,
    cwd: Path,
    env_extra: dict[str, str] | None = None,
    preexec_fn: Callable[[], None] | None = None,
) -> subprocess.Popen:
    """The command, in a process group of its own (so a hang can be ended with all its workers)."""
    return subprocess.Popen(
        [sys.executable, "-m", "crawler.cli", *(str(a) for a in args)],
        cwd=cwd,
        env=_env(env_extra),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        encoding="utf-8",
        errors="replace",
        preexec_fn=preexec_fn,
        start_new_session=True,
    )


def _kill_group(process: subprocess.Popen) -> None:
    """End the process we started and everything in its process group."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(process.pid, signal.SIGKILL)


def _finish(process: subprocess.Popen, timeout: float, what: str) -> subprocess.CompletedProcess:
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(process)
        out, err = process.communicate()
        pytest.fail(f"{what}: no exit within {timeout} s; last stderr line: {_last_line(err)!r}")
    except BaseException:
        _kill_group(process)
        raise
    return subprocess.CompletedProcess(process.args, process.returncode, out, err)


def crawler(
    *args: object,
    cwd: Path,
    timeout: float = TIMEOUT,
    env_extra: dict[str, str] | None = None,
    preexec_fn: Callable[[], None] | None = None,
) -> subprocess.CompletedProcess:
    """Run `crawler ARGS` as a user would (a subprocess) and wait for it, at most `timeout` seconds."""
    process = _start(*args, cwd=cwd, env_extra=env_extra, preexec_fn=preexec_fn)
    return _finish(process, timeout, f"crawler {' '.join(str(a) for a in args)}")


def _lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


def _last_line(text: str) -> str:
    lines = _lines(text)
    return lines[-1] if lines else ""


def _why(result: subprocess.CompletedProcess) -> str:
    return f"exit {result.returncode}; last stderr line: {_last_line(result.stderr)!r}\n--- stderr ---\n{result.stderr}"


def assert_one_line_error(result: subprocess.CompletedProcess, code: int = 2) -> str:
    """Exit `code`, at most 3 non-empty stderr lines, no traceback; returns the last stderr line."""
    assert result.returncode == code, f"expected exit {code}: {_why(result)}"
    assert "Traceback" not in result.stderr, f"traceback: {_why(result)}"
    lines = _lines(result.stderr)
    assert len(lines) <= 3, f"{len(lines)} stderr lines (at most 3): {_why(result)}"
    return lines[-1] if lines else ""


def _assert_no_traceback(result: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in result.stderr, f"traceback: {_why(result)}"


# --- the base run and copies of it ---


@pytest.fixture(scope="module")
def base_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One small finished run (qlearning, 200 decisions on 5 × 7 buckets, no recording), never changed."""
    root = tmp_path_factory.mktemp("base")
    base = root / "base"
    result = crawler(
        "train", "--agent", "qlearning", "--decisions", BASE_DECISIONS, "--eval-interval", "100", *SMALL,
        "--no-regret", "--no-record", "--quiet", "--run-dir", base, cwd=root,
    )  # fmt: skip
    assert result.returncode == 0, _why(result)
    return base


@pytest.fixture
def run_copy(base_run: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(base_run, copy)
    return copy


def _checkpoint(run: Path) -> Path:
    return run / "checkpoint.npz"


def _load_checkpoint(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    return arrays, json.loads(str(arrays.pop("meta")))


def _assert_empty_or_absent(path: Path) -> None:
    assert not path.exists() or (path.is_dir() and not any(path.iterdir())), (
        f"{path} was left behind: {sorted(p.name for p in path.iterdir()) if path.is_dir() else 'a file'}"
    )


def _temporary_files(run: Path) -> list[str]:
    return sorted(p.name for p in run.iterdir() if p.name.endswith(".tmp"))


# --- A. checkpoint metadata and arrays not type-checked ---


def _lying_npy_header() -> bytes:
    """An .npy member whose header claims 100,000,000,000 × 5 float64 (4 TB), followed by 16 bytes."""
    buffer = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": (100_000_000_000, 5)}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue() + b"\0" * 16


def _replace_zip_member(path: Path, name: str, content: bytes) -> None:
    with zipfile.ZipFile(path) as archive:
        members = {member: archive.read(member) for member in archive.namelist()}
    assert name in members, sorted(members)
    members[name] = content
    with zipfile.ZipFile(path, "w") as archive:
        for member, data in members.items():
            archive.writestr(member, data)


def _rewrite_checkpoint(path: Path, change: Callable[[dict[str, np.ndarray], dict[str, Any]], Any]) -> None:
    """np.load the checkpoint, let `change` edit arrays and meta (or return the meta text), np.savez it back."""
    arrays, meta = _load_checkpoint(path)
    text = change(arrays, meta)
    arrays["meta"] = np.array(text if isinstance(text, str) else json.dumps(meta))
    np.savez(path, **arrays)


def _set_meta(**values: Any) -> Callable[[dict[str, np.ndarray], dict[str, Any]], None]:
    return lambda arrays, meta: meta.update(values)


def _delete_meta(key: str) -> Callable[[dict[str, np.ndarray], dict[str, Any]], None]:
    return lambda arrays, meta: meta.pop(key)


def _only_format(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    meta.clear()
    meta["format"] = 1


def _three_evaluation_columns(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    arrays["history.evaluations"] = arrays["history.evaluations"][:, :3].copy()


def _complex_q(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    arrays["agent.q"] = arrays["agent.q"].astype(np.complex128)


def _set_array(
    name: str, value: Any, row: int | None = None
) -> Callable[[dict[str, np.ndarray], dict[str, Any]], None]:
    def change(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        array = arrays[name].copy()
        if row is None:
            array[...] = value
        else:
            array[row, 0] = value
        arrays[name] = array

    return change


def _huge_rng_state(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    meta["agent"]["rng"]["state"]["state"] = 10**100


CHECKPOINT_DAMAGE: dict[str, Callable[[Path], None]] = {
    "meta=format-only": lambda p: _rewrite_checkpoint(p, _only_format),
    "meta-without-agent": lambda p: _rewrite_checkpoint(p, _delete_meta("agent")),
    "decision=abc": lambda p: _rewrite_checkpoint(p, _set_meta(decision="abc")),
    "decision=null": lambda p: _rewrite_checkpoint(p, _set_meta(decision=None)),
    "decision=-5": lambda p: _rewrite_checkpoint(p, _set_meta(decision=-5)),
    "decision=1e12": lambda p: _rewrite_checkpoint(p, _set_meta(decision=10**12)),
    "evaluations-3-columns-of-7": lambda p: _rewrite_checkpoint(p, _three_evaluation_columns),
    "optimal_speed=fast": lambda p: _rewrite_checkpoint(p, _set_meta(optimal_speed="fast")),
    "meta-not-json": lambda p: _rewrite_checkpoint(p, lambda arrays, meta: "{not json"),
    "meta-json-list": lambda p: _rewrite_checkpoint(p, lambda arrays, meta: json.dumps([1, 2, 3])),
    "agent.q-complex128": lambda p: _rewrite_checkpoint(p, _complex_q),
    "npy-header-shape=1e11x5": lambda p: _replace_zip_member(p, "history.rewards.npy", _lying_npy_header()),
    # Values that pass the schema and used to fail later, inside training (found by review).
    "evaluations-decision=nan": lambda p: _rewrite_checkpoint(p, _set_array("history.evaluations", np.nan, row=0)),
    "agent.q=1e308": lambda p: _rewrite_checkpoint(p, _set_array("agent.q", 1e308)),
    "agent.counts=-1": lambda p: _rewrite_checkpoint(p, _set_array("agent.counts", -1)),
    "agent.counts=int64-max": lambda p: _rewrite_checkpoint(p, _set_array("agent.counts", np.iinfo(np.int64).max)),
    "agent.legal_masks=0": lambda p: _rewrite_checkpoint(p, _set_array("agent.legal_masks", 0)),
    "rng-state=1e100": lambda p: _rewrite_checkpoint(p, _huge_rng_state),
    "meta-nested-100k-deep": lambda p: _rewrite_checkpoint(p, lambda arrays, meta: "[" * 100_000 + "]" * 100_000),
    "stray-array": lambda p: _rewrite_checkpoint(p, lambda arrays, meta: arrays.update(junk=np.zeros(3))),
    # The chunked history: the current chunk must start on a chunk boundary and hold what the decision says.
    "history_start=7": lambda p: _rewrite_checkpoint(p, _set_meta(history_start=7)),
    "history_start=-10000": lambda p: _rewrite_checkpoint(p, _set_meta(history_start=-10_000)),
    "earlier_reward=nan": lambda p: _rewrite_checkpoint(p, _set_meta(earlier_reward=float("nan"))),
}

RUN_COMMANDS: dict[str, Callable[[Path], list[object]]] = {
    "train-resume": lambda run: ["train", "--resume", run, "--decisions", "400", "--quiet"],
    "replay": lambda run: ["replay", run, "--decisions", "5"],
}


@pytest.mark.parametrize("command", list(RUN_COMMANDS), ids=[f"{c}-exit2" for c in RUN_COMMANDS])
@pytest.mark.parametrize("damage", list(CHECKPOINT_DAMAGE))
def test_a_lying_checkpoint_is_refused_and_kept(run_copy: Path, tmp_path: Path, damage: str, command: str) -> None:
    CHECKPOINT_DAMAGE[damage](_checkpoint(run_copy))
    before = _checkpoint(run_copy).read_bytes()
    result = crawler(*RUN_COMMANDS[command](run_copy), cwd=tmp_path)
    assert_one_line_error(result, 2)
    assert _checkpoint(run_copy).read_bytes() == before, "the checkpoint was changed"


# --- B. config.json not type-checked ---


def _set_run(**values: Any) -> Callable[[Any], Any]:
    def change(document: Any) -> Any:
        document["run"].update(values)
        return document

    return change


def _set_env(**values: Any) -> Callable[[Any], Any]:
    def change(document: Any) -> Any:
        document["run"]["env"].update(values)
        return document

    return change


def _set_document(key: str, value: Any) -> Callable[[Any], Any]:
    def change(document: Any) -> Any:
        document[key] = value
        return document

    return change


def _without_run(document: Any) -> Any:
    del document["run"]
    return document


CONFIG_DAMAGE: dict[str, Callable[[Any], Any]] = {
    "run=[]": _set_document("run", []),
    "run=x": _set_document("run", "x"),
    "run-missing": _without_run,
    "decisions=1e30": _set_run(decisions=10**30),
    "decisions=1e12": _set_run(decisions=10**12),
    "xml_file=123": _set_env(xml_file=123),
    "hyperparameters=ab": _set_run(hyperparameters="ab"),
    "eval_warmup=1e30": _set_run(eval_warmup=10**30),
    "agent=empty": _set_run(agent=""),
    "not-json": lambda document: "{not json",
    "json-list": lambda document: [document],
    "recording_id=empty": _set_document("recording_id", ""),
    "effective=ab": _set_document("effective", "ab"),
    "effective-hyperparameters=[]": _set_document("effective", {"hyperparameters": []}),
    "effective-gamma=7": _set_document("effective", {"hyperparameters": {"gamma": 7.0}}),
}
REPLAYED_CONFIG_DAMAGE = [
    "run=[]",
    "run-missing",
    "decisions=1e30",
    "decisions=1e12",
    "xml_file=123",
    "eval_warmup=1e30",
    "not-json",
    "json-list",
]
# `train --config RUN_DIR/config.json` reads the run and its effective hyperparameters, not the recording id.
CONFIGURED_DAMAGE = [damage for damage in CONFIG_DAMAGE if damage != "recording_id=empty"]
CONFIG_CASES = (
    [(damage, "train-resume") for damage in CONFIG_DAMAGE if not damage.startswith("effective")]
    + [(damage, "replay") for damage in REPLAYED_CONFIG_DAMAGE]
    + [(damage, "train-config") for damage in CONFIGURED_DAMAGE]
)


def _damage_config(run: Path, damage: str) -> None:
    path = run / "config.json"
    changed = CONFIG_DAMAGE[damage](json.loads(path.read_text()))
    path.write_text(changed if isinstance(changed, str) else json.dumps(changed))


@pytest.mark.parametrize(
    ("damage", "command"), CONFIG_CASES, ids=[f"{damage}-{command}-exit2" for damage, command in CONFIG_CASES]
)
def test_b_lying_config_is_refused_and_the_checkpoint_kept(
    run_copy: Path, tmp_path: Path, damage: str, command: str
) -> None:
    _damage_config(run_copy, damage)
    before = _checkpoint(run_copy).read_bytes()
    args = {
        "train-resume": ["train", "--resume", run_copy, "--quiet"],
        "replay": ["replay", run_copy],
        "train-config": ["train", "--config", run_copy / "config.json", "--run-dir", tmp_path / "new", "--quiet"],
    }[command]
    result = crawler(*args, cwd=tmp_path, timeout=TIMEOUT)
    assert_one_line_error(result, 2)
    assert _checkpoint(run_copy).read_bytes() == before, "the checkpoint was changed"
    assert not (tmp_path / "new").exists() or not any((tmp_path / "new").iterdir()), "a run was started"


# --- C. sizes never bounded before allocating ---

TRAIN_QUIET = ["--no-regret", "--no-record", "--quiet", *SMALL]
SIZE_CASES: dict[str, list[object]] = {
    "train-decisions=1e12": ["train", "--decisions", "1000000000000", *TRAIN_QUIET],
    "train-decisions=1e18": ["train", "--decisions", str(10**18), *TRAIN_QUIET],
    "train-eval-warmup=1e12": ["train", "--decisions", "100", "--eval-warmup", "1000000000000", *TRAIN_QUIET],
    "train-eval-decisions=1e12": ["train", "--decisions", "100", "--eval-decisions", "1000000000000", *TRAIN_QUIET],
    "bench-decisions=1e12": ["bench", "--decisions", "1000000000000", "--rounds", "1", *SMALL],
    "compare-decisions=1e12": ["compare", "--decisions", "1000000000000", "--seeds", "1", "--agents", "rmax", *SMALL],
    "optimal-arm-buckets=10000": ["optimal", "--arm-buckets", "10000", "--hand-buckets", "13"],
    "optimal-walk-decisions=1e12": ["optimal", "--walk-decisions", "1000000000000", *SMALL],
    # A decision that would take 2.5e11 physics steps, and a demo of 1e12 gait cycles (found by review).
    "train-control-period=1e9": [
        "train", "--decisions", "100", "--control-period", "1e9", "--settle-limit", "1e9", *TRAIN_QUIET,
    ],
    "demo-cycles=1e12": ["demo", "--cycles", "1000000000000", *SMALL],
}  # fmt: skip


@pytest.mark.parametrize("case", list(SIZE_CASES), ids=[f"{case}-exit2" for case in SIZE_CASES])
def test_c_a_size_beyond_reason_is_refused_quickly(tmp_path: Path, case: str) -> None:
    args = list(SIZE_CASES[case])
    output = tmp_path / "out"
    if args[0] == "train":
        args += ["--run-dir", output]
    elif args[0] == "compare":
        args += ["--jobs", "1", "--output-dir", output]
    result = crawler(*args, cwd=tmp_path, timeout=QUICK)
    assert_one_line_error(result, 2)
    _assert_empty_or_absent(output)
    assert not (tmp_path / "logs").exists(), "a default output folder was made"


# --- D. hyperparameters whose products overflow ---

OVERFLOW_CASES: dict[str, tuple[list[str], bool]] = {  # flags, whether only exit 2 will do
    "rmax-bonus-beta=1e308-exit2": (["--agent", "rmax", "--bonus-beta", "1e308"], True),
    "explore-k=1e308-gamma=0.999-exit2-or-finite": (["--agent", "explore", "--k", "1e308", "--gamma", "0.999"], False),
    "qlearning-initial-q=1e308-exit2": (["--agent", "qlearning", "--initial-q", "1e308"], True),
    "rmax-reward-bound=1e300-gamma=0.999-exit2-or-finite": (
        ["--agent", "rmax", "--reward-bound", "1e300", "--gamma", "0.999"],
        False,
    ),
}


@pytest.mark.parametrize("case", list(OVERFLOW_CASES))
def test_d_overflowing_hyperparameters_are_refused_or_stay_finite(tmp_path: Path, case: str) -> None:
    flags, must_refuse = OVERFLOW_CASES[case]
    run = tmp_path / "run"
    result = crawler(
        "train", *flags, "--decisions", "200", "--eval-interval", "100", *TRAIN_QUIET, "--run-dir", run, cwd=tmp_path
    )
    if must_refuse or result.returncode != 0:
        assert_one_line_error(result, 2)
        return
    _assert_no_traceback(result)
    arrays, meta = _load_checkpoint(_checkpoint(run))
    assert meta["decision"] == 200
    regret = METRIC_COLUMNS.index("cumulative_regret")  # NaN by design without a yardstick (--no-regret)
    arrays["history.evaluations"] = np.delete(arrays["history.evaluations"], regret, axis=1)
    for name, array in arrays.items():
        if np.issubdtype(array.dtype, np.inexact):
            assert np.all(np.isfinite(array)), f"{name} holds inf or NaN"


# --- E. signals during one long call ---


def _wait_for(condition: Callable[[], bool], seconds: float, process: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        if process.poll() is not None:
            _, err = process.communicate()
            pytest.fail(f"exited {process.returncode} before {what}; last stderr line: {_last_line(err)!r}")
        if time.monotonic() > deadline:
            _kill_group(process)
            process.communicate()
            pytest.fail(f"{what} did not happen within {seconds} s")
        time.sleep(0.1)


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


def _group_members(pgid: int, needle: str) -> list[str]:
    """Live processes in process group `pgid`, or whose command line holds `needle`."""
    return [
        f"{pid}: {cmdline[:120]}"
        for pid, state, group, cmdline in _processes()
        if state != "Z" and pid != os.getpid() and (group == pgid or needle in cmdline)
    ]


def _stop(process: subprocess.Popen, signum: int, within: float, what: str) -> subprocess.CompletedProcess:
    process.send_signal(signum)
    return _finish(process, within, f"{what} after {signal.Signals(signum).name}")


SIGNAL_IDS = ["sigint-exit130", "sigterm-exit143"]


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=SIGNAL_IDS)
def test_e_signal_during_a_long_evaluation_stops_within_10s(tmp_path: Path, signum: int, code: int) -> None:
    run = tmp_path / "run"
    process = _start(
        "train", "--eval-decisions", "1000000", "--eval-interval", "50", "--decisions", "100", "--no-regret",
        "--quiet", *SMALL, "--run-dir", run, cwd=tmp_path,
    )  # fmt: skip
    try:
        _wait_for(_checkpoint(run).exists, TIMEOUT, process, "the first checkpoint")
        time.sleep(2.0)  # decision 50 is reached in well under a second: now inside the evaluation
        result = _stop(process, signum, 10, "train")
    finally:
        _kill_group(process)
    assert result.returncode == code, f"expected exit {code}: {_why(result)}"
    _assert_no_traceback(result)  # the stop summary (how to resume) goes to stderr and may be longer
    replayed = crawler("replay", run, "--decisions", "5", cwd=tmp_path)
    assert replayed.returncode == 0, f"replay of the stopped run: {_why(replayed)}"


def test_e_sigint_during_the_oracle_walk_exit130(tmp_path: Path) -> None:
    process = _start("optimal", "--walk-decisions", "5000000", *SMALL, "--no-cache", cwd=tmp_path)
    try:
        time.sleep(4.0)  # imported, model built: inside the walk
        assert process.poll() is None, f"exited {process.returncode} before the signal"
        result = _stop(process, signal.SIGINT, 10, "optimal")
    finally:
        _kill_group(process)
    assert_one_line_error(result, 130)


def test_e_sigterm_to_compare_leaves_no_workers_exit143(tmp_path: Path) -> None:
    output = tmp_path / f"cmp-{os.getpid()}-{time.monotonic_ns()}"
    process = _start(
        "compare", "--agents", "qlearning", "--seeds", "2", "--decisions", "100000", "--jobs", "2", *SMALL,
        "--output-dir", output, cwd=tmp_path,
    )  # fmt: skip
    try:
        # The oracle is solved first (seconds); then the workers start: wait for them, then let them train.
        _wait_for(lambda: len(_group_members(process.pid, output.name)) >= 3, 90, process, "the compare workers")
        time.sleep(3.0)
        result = _stop(process, signal.SIGTERM, 15, "compare")
        deadline = time.monotonic() + 5
        while _group_members(process.pid, output.name) and time.monotonic() < deadline:
            time.sleep(0.1)
        leftovers = _group_members(process.pid, output.name)
    finally:
        _kill_group(process)
    assert result.returncode in (143, 130), f"expected exit 143 (or 130): {_why(result)}"
    _assert_no_traceback(result)
    assert not leftovers, f"worker processes left running: {leftovers}"


# --- F. broken or stiff models ---


def _variant(text: str, old: str, new: str) -> str:
    assert old in text, f"the packaged model no longer has {old!r}"
    return text.replace(old, new)


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """MJCF variants of the packaged crawler, by case name -> the --xml argument."""
    folder = tmp_path_factory.mktemp("models")
    text = default_xml_file().read_text()
    chain = "".join(
        f'<body name="b{i}" pos="0 0 0.01"><geom type="sphere" size="0.001" contype="0" conaffinity="0"/>'
        for i in range(20000)
    )
    flat = "".join(
        f'<body name="b{i}" pos="{i} 5 0.01"><geom type="sphere" size="0.001"/></body>' for i in range(20000)
    )
    variants = {
        "arm-kp=1e12": _variant(text, 'kp="8" forcerange="-3 3"', 'kp="1e12" forcerange="-1e12 1e12"'),
        "gravity=-1e30": _variant(text, 'gravity="0 0 -9.81"', 'gravity="0 0 -1e30"'),
        "torso-pos=nan": _variant(text, '<body name="torso" pos="0 0 0.04"', '<body name="torso" pos="nan 0 0.04"'),
        "timestep=0": _variant(text, 'timestep="0.004"', 'timestep="0"'),
        "timestep=-1": _variant(text, 'timestep="0.004"', 'timestep="-1"'),
        "timestep=nan": _variant(text, 'timestep="0.004"', 'timestep="nan"'),
        "bodies=20000-chain": _variant(text, "  </worldbody>", chain + "</body>" * 20000 + "\n  </worldbody>"),
        "bodies=20000-flat": _variant(text, "  </worldbody>", flat + "\n  </worldbody>"),
        "empty-file": "",
        "timestep=1e-9": _variant(text, 'timestep="0.004"', 'timestep="1e-9"'),
        "replicate-200000": _variant(
            text,
            "  </worldbody>",
            '<replicate count="200000" offset="0.01 0 0"><body name="r" pos="0 3 0.01">'
            '<geom type="sphere" size="0.001"/></body></replicate>\n  </worldbody>',
        ),
    }
    paths = {}
    for name, content in variants.items():
        path = folder / f"{name}.xml"
        path.write_text(content)
        paths[name] = str(path)
    (folder / "a-directory").mkdir()
    paths["directory"] = str(folder / "a-directory")
    paths["xml=empty-string"] = ""
    return paths


MODEL_CASES = [
    "arm-kp=1e12",
    "gravity=-1e30",
    "torso-pos=nan",
    "timestep=0",
    "timestep=-1",
    "timestep=nan",
    "bodies=20000-chain",
    "bodies=20000-flat",
    "empty-file",
    "timestep=1e-9",
    "replicate-200000",
    "directory",
    "xml=empty-string",
]
MODEL_COMMANDS = ["train", "bench"]


@pytest.mark.parametrize("command", MODEL_COMMANDS, ids=[f"{c}-exit2" for c in MODEL_COMMANDS])
@pytest.mark.parametrize("model", MODEL_CASES)
def test_f_a_broken_model_is_one_line_and_not_a_corrupt_checkpoint(
    models: dict[str, str], tmp_path: Path, model: str, command: str
) -> None:
    xml = models[model]
    if command == "train":
        args = ["train", "--xml", xml, "--no-regret", "--quiet", "--run-dir", tmp_path / "run", "--decisions", "50"]
    else:
        args = ["bench", "--xml", xml, "--decisions", "20", "--rounds", "1"]
    big = model.startswith("bodies=")
    result = crawler(*args, *SMALL, cwd=tmp_path, timeout=QUICK if big else TIMEOUT)
    line = assert_one_line_error(result, 2)
    assert "corrupt" not in line.lower(), f"a diverging model is not a corrupt checkpoint: {line!r}"
    if big:
        assert re.search(r"bod(y|ies)|nest|deep|limit|too many", line, re.IGNORECASE), f"names no limit: {line!r}"


# --- G. disk and permissions ---


def _file_size_limit(limit: int) -> Callable[[], None]:
    """A preexec_fn: files may grow to `limit` bytes (a full disk: writes fail with EFBIG, no SIGXFSZ)."""

    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    return apply


def _assert_checkpoint_intact(run: Path, before: bytes) -> None:
    """The checkpoint is the old one, or a complete newer one; no temporary file is left."""
    path = _checkpoint(run)
    if path.read_bytes() != before:
        _, meta = _load_checkpoint(path)  # a complete, loadable file (raises if not)
        assert meta["decision"] >= BASE_DECISIONS
    else:
        _load_checkpoint(path)
    assert not _temporary_files(run), f"temporary files left: {_temporary_files(run)}"


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_g_read_only_run_folder_on_resume_exit2(run_copy: Path, tmp_path: Path) -> None:
    before = _checkpoint(run_copy).read_bytes()
    run_copy.chmod(0o555)
    try:
        result = crawler("train", "--resume", run_copy, "--decisions", "400", "--quiet", cwd=tmp_path)
    finally:
        run_copy.chmod(0o755)
    assert_one_line_error(result, 2)
    assert _checkpoint(run_copy).read_bytes() == before


@pytest.mark.parametrize("record", [False, True], ids=["no-record-exit2", "record-exit2"])
def test_g_full_disk_during_resume_keeps_a_loadable_checkpoint(run_copy: Path, tmp_path: Path, record: bool) -> None:
    before = _checkpoint(run_copy).read_bytes()
    limit = len(before) + 4096  # the resumed run's next checkpoint (decision 1000) is larger
    args = ["train", "--resume", run_copy, "--decisions", "2000", "--quiet", *([] if record else ["--no-record"])]
    result = crawler(*args, cwd=tmp_path, preexec_fn=_file_size_limit(limit))
    assert_one_line_error(result, 2)
    _assert_checkpoint_intact(run_copy, before)


def test_g_full_disk_cuts_the_replay_video_exit2(run_copy: Path, tmp_path: Path) -> None:
    before = _checkpoint(run_copy).read_bytes()
    video = tmp_path / "gait.mp4"  # about 40 kB for 5 decisions
    result = crawler(
        "replay", run_copy, "--decisions", "5", "--video", video, cwd=tmp_path, preexec_fn=_file_size_limit(16384)
    )
    assert_one_line_error(result, 2)
    assert _checkpoint(run_copy).read_bytes() == before


# A short walk and a short search: each solve takes ~2 s.
ORACLE_ARGS = ["optimal", *SMALL, "--walk-decisions", "600", "--search-evaluations", "10"]


@pytest.fixture(scope="module")
def oracle_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A cache folder holding the one entry `crawler optimal` (ORACLE_ARGS) wrote and reads."""
    folder = tmp_path_factory.mktemp("oracle-cache")
    result = crawler(*ORACLE_ARGS, cwd=folder, env_extra={"CRAWLER_CACHE_DIR": str(folder)})
    assert result.returncode == 0, _why(result)
    assert len(list(folder.glob("oracle-*.json"))) == 1, sorted(p.name for p in folder.iterdir())
    return folder


def _yardstick_string(text: str) -> str:
    document = json.loads(text)
    document["yardstick"] = "x"  # the right key and version, a wrong type
    return json.dumps(document)


def _yardstick_value(value: float) -> Callable[[str], str]:
    def change(text: str) -> str:
        document = json.loads(text)
        document["yardstick"] = value  # the right key and type, an impossible value
        return json.dumps(document)

    return change


CACHE_DAMAGE: dict[str, Callable[[str], str]] = {
    "yardstick=nan": _yardstick_value(float("nan")),
    "yardstick=1e308": _yardstick_value(1e308),
    "[]": lambda text: "[]",
    "{}": lambda text: "{}",
    "yardstick=x-only": lambda text: json.dumps({"yardstick": "x"}),
    "yardstick=x-with-valid-key": _yardstick_string,
    "truncated": lambda text: text[: len(text) // 2],
}


@pytest.mark.parametrize("damage", list(CACHE_DAMAGE), ids=[f"cache={d}-exit0" for d in CACHE_DAMAGE])
def test_g_damaged_oracle_cache_is_solved_again(oracle_cache: Path, tmp_path: Path, damage: str) -> None:
    cache = tmp_path / "cache"
    shutil.copytree(oracle_cache, cache)
    (entry,) = cache.glob("oracle-*.json")
    entry.write_text(CACHE_DAMAGE[damage](entry.read_text()))
    result = crawler(*ORACLE_ARGS, cwd=tmp_path, env_extra={"CRAWLER_CACHE_DIR": str(cache)})
    assert result.returncode == 0, f"expected exit 0: {_why(result)}"
    _assert_no_traceback(result)
    assert "yardstick (best executed gait)" in result.stdout
    assert "read from cache" not in result.stdout, "a damaged cache entry was used"


def test_g_orphan_temporary_checkpoint_is_removed_on_resume_exit0(run_copy: Path, tmp_path: Path) -> None:
    dead = 999999
    while Path(f"/proc/{dead}").exists():
        dead += 1
    orphan = run_copy / f".checkpoint.npz.{dead}.tmp"
    orphan.write_bytes(b"PK\x03\x04 half a checkpoint")
    result = crawler("train", "--resume", run_copy, "--decisions", "300", "--quiet", "--no-record", cwd=tmp_path)
    assert result.returncode == 0, f"expected exit 0: {_why(result)}"
    _assert_no_traceback(result)
    assert not orphan.exists(), "the orphan temporary checkpoint is still there"


# --- H. two writers on one run folder ---


def _assert_recording_verifies(path: Path) -> None:
    assert path.is_file(), f"no recording at {path}"
    check = subprocess.run(
        [str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=TIMEOUT, check=False
    )
    assert check.returncode == 0, f"rerun rrd verify {path}: {check.stderr[-500:]}"


def _race(make_args: Callable[[], Sequence[object]], cwd: Path) -> tuple[subprocess.Popen, subprocess.Popen, list]:
    """Start two copies of a command back to back; return them and their results in the same order."""
    first = _start(*make_args(), cwd=cwd)
    second = _start(*make_args(), cwd=cwd)
    try:
        results = [_finish(p, TIMEOUT, "racing writer") for p in (first, second)]
    finally:
        _kill_group(first)
        _kill_group(second)
    return first, second, results


def _assert_one_winner(
    first: subprocess.Popen, second: subprocess.Popen, results: list[subprocess.CompletedProcess]
) -> None:
    codes = sorted(r.returncode for r in results)
    assert codes == [0, 2], f"exit codes {[r.returncode for r in results]} (one 0, one 2): " + " | ".join(
        _why(r) for r in results
    )
    winner_index = 0 if results[0].returncode == 0 else 1
    winner, loser = (first, second)[winner_index], results[1 - winner_index]
    line = assert_one_line_error(loser, 2)
    assert str(winner.pid) in line or re.search(r"in use|not empty", line, re.IGNORECASE), (
        f"the loser's line names neither the winner (pid {winner.pid}) nor a busy folder: {line!r}"
    )


@pytest.mark.parametrize("attempt", range(1, 6), ids=[f"new-run-race-{i}-exit0-and-exit2" for i in range(1, 6)])
def test_h_two_new_runs_in_one_folder(tmp_path: Path, attempt: int) -> None:
    run = tmp_path / "same"
    args = ["train", "--run-dir", run, "--decisions", "300", "--no-regret", "--quiet", *SMALL]
    first, second, results = _race(lambda: args, tmp_path)
    _assert_one_winner(first, second, results)
    _, meta = _load_checkpoint(_checkpoint(run))
    assert meta["decision"] == 300
    _assert_recording_verifies(run / "recording.rrd")


@pytest.mark.parametrize("attempt", range(1, 4), ids=[f"resume-race-{i}-exit0-and-exit2" for i in range(1, 4)])
def test_h_two_resumes_of_one_folder(run_copy: Path, tmp_path: Path, attempt: int) -> None:
    args = ["train", "--resume", run_copy, "--decisions", "400", "--quiet"]
    first, second, results = _race(lambda: args, tmp_path)
    _assert_one_winner(first, second, results)
    _, meta = _load_checkpoint(_checkpoint(run_copy))
    assert meta["decision"] == 400
    _assert_recording_verifies(run_copy / f"recording-from-{BASE_DECISIONS}.rrd")


# --- I. empty strings ---

COMPARE_SMALL = ["--seeds", "1", "--decisions", "50", "--jobs", "1", *SMALL]
EMPTY_CASES: dict[str, list[object]] = {
    "train-agent=empty": ["train", "--agent", "", "--decisions", "50", *TRAIN_QUIET, "--run-dir", "run"],
    "train-xml=empty": ["train", "--xml", "", "--decisions", "50", *TRAIN_QUIET, "--run-dir", "run"],
    "train-run-dir=empty": ["train", "--run-dir", "", "--decisions", "50", *TRAIN_QUIET],
    "replay-run-dir=empty": ["replay", ""],
    "compare-agents=empty": ["compare", "--agents", "", *COMPARE_SMALL, "--output-dir", "out"],
    "compare-output-dir=empty": ["compare", "--agents", "qlearning", *COMPARE_SMALL, "--output-dir", ""],
    "train-resume=empty": ["train", "--resume", ""],
    "compare-output-dir=/etc": ["compare", "--agents", "qlearning", *COMPARE_SMALL, "--output-dir", "/etc"],
}


@pytest.mark.parametrize("case", list(EMPTY_CASES), ids=[f"{case}-exit2" for case in EMPTY_CASES])
def test_i_empty_names_and_paths_are_refused(tmp_path: Path, case: str) -> None:
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    result = crawler(*EMPTY_CASES[case], cwd=cwd)
    line = assert_one_line_error(result, 2)
    assert not (cwd / "logs").exists(), "a default folder under ./logs was made"
    _assert_empty_or_absent(cwd / "run")
    _assert_empty_or_absent(cwd / "out")
    if case == "compare-output-dir=/etc":
        assert "--resume" not in line, f"compare has no --resume: {line!r}"


# --- J. transfer: runs and scales that are not ---


def _junk_checkpoint(run: Path) -> Path:
    _checkpoint(run).write_bytes(b"PK\x03\x04 not a zip at all")
    return run


def _empty_study(tmp: Path) -> Path:
    from crawler.studies.table import ResultsTable

    (tmp / "study").mkdir()
    ResultsTable(tmp / "study" / "results.csv")  # a header, no finished cell
    return tmp / "study"


TRANSFER_CASES: dict[str, Callable[[Path, Path], list[object]]] = {
    "empty-study": lambda run, tmp: ["transfer", _empty_study(tmp)],
    "not-a-run-folder": lambda run, tmp: ["transfer", tmp],
    "no-such-folder": lambda run, tmp: ["transfer", tmp / "missing"],
    "corrupt-checkpoint": lambda run, tmp: ["transfer", _junk_checkpoint(run)],
    "friction=0": lambda run, tmp: ["transfer", run, "--friction", "0,1"],
    "friction=-1": lambda run, tmp: ["transfer", run, "--friction=-1"],
    "mass=abc": lambda run, tmp: ["transfer", run, "--mass", "abc"],
    "mass=nan": lambda run, tmp: ["transfer", run, "--mass", "1,nan"],
    "friction=empty": lambda run, tmp: ["transfer", run, "--friction", ""],
    "mass=comma": lambda run, tmp: ["transfer", run, "--mass", ","],
    "output-dir=/etc": lambda run, tmp: ["transfer", run, "--output-dir", "/etc"],
    "output-dir-under-a-file": lambda run, tmp: ["transfer", run, "--output-dir", tmp / "run" / "config.json" / "out"],
}


@pytest.mark.parametrize("case", list(TRANSFER_CASES), ids=[f"transfer-{case}-exit2" for case in TRANSFER_CASES])
def test_j_transfer_refuses_what_is_no_run_or_no_scale(run_copy: Path, tmp_path: Path, case: str) -> None:
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    result = crawler(*TRANSFER_CASES[case](run_copy, tmp_path), cwd=cwd, timeout=QUICK)
    assert_one_line_error(result, 2)
    assert not (cwd / "logs").exists(), "a default output folder was made before the input was checked"


# --- found by review: more ways in ---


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
    _assert_empty_or_absent(tmp_path / "out")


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
    process = _start(
        "compare", "--agents", "qlearning", "--seeds", "200", "--decisions", "300", "--jobs", "1", *SMALL,
        "--output-dir", output, cwd=tmp_path,
    )  # fmt: skip
    try:
        _wait_for(lambda: output.is_dir(), 60, process, "the compare output folder")
        time.sleep(4.0)  # the oracle, then a few seeds
        result = _stop(process, signum, 10, "compare --jobs 1")
    finally:
        _kill_group(process)
    assert result.returncode == code, f"expected exit {code}: {_why(result)}"
    _assert_no_traceback(result)
