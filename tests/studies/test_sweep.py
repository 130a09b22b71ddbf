"""`crawler sweep` and its engine: the grid, the append-only table and its resume, the local pool and Ray
giving the same cells, a killed worker's cell retried once, Ctrl-C, and the tuning protocol."""

from __future__ import annotations

import csv
import dataclasses
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from polling import cpu_seconds, descendants, wait_for

from crawler.cli import main
from crawler.envs import EnvConfig
from crawler.errors import CrawlerError
from crawler.runs import RunConfig
from crawler.studies.backends import Backend, TaskTimes
from crawler.studies.sweep import SweepSpec, configurations, read_grid_file, run_sweep
from crawler.studies.table import ResultsTable, cell_id
from crawler.studies.tuning import tune

SMALL_ENV = EnvConfig(arm_buckets=5, hand_buckets=7)
SMALL = ["--arm-buckets", "5", "--hand-buckets", "7"]
YARDSTICK = 0.0136  # about the 5 × 7 robot's optimum: the tests that call the engine need no oracle


def _spec(**changes: object) -> SweepSpec:
    spec = SweepSpec(
        axes={"agent": ["qlearning", "rmax"], "gamma": [0.8, 0.9]},
        seeds=[0, 1],
        decisions=300,
        eval_interval=100,
        env_config=SMALL_ENV,
    )
    return dataclasses.replace(spec, **changes)


def _yardstick(env: EnvConfig) -> float:
    return YARDSTICK * env.friction_scale


def _fields(result: object) -> dict:
    """A result's numbers and curves, for exact comparison (the worker's speed is wall clock, so not compared)."""
    data = dataclasses.asdict(result)  # type: ignore[call-overload]
    data.pop("decisions_per_second")
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in data.items()}


# --- the grid ---
def test_the_grid_applies_each_axis_to_the_agents_that_take_it() -> None:
    spec = _spec(axes={"agent": ["qlearning", "rmax"], "epsilon": [0.1, 0.5], "friction_scale": [0.5, 1]})
    found = configurations(spec)
    # epsilon is qlearning's only: rmax varies on friction alone. Integer 1 is the float field's 1.0.
    assert [c.label for c in found] == [
        "qlearning epsilon=0.1 friction_scale=0.5",
        "qlearning epsilon=0.1 friction_scale=1",
        "qlearning epsilon=0.5 friction_scale=0.5",
        "qlearning epsilon=0.5 friction_scale=1",
        "rmax friction_scale=0.5",
        "rmax friction_scale=1",
    ]
    assert found[1].env_config == SMALL_ENV and isinstance(found[1].env_config.friction_scale, float)
    assert found[2].hyperparameters == {"epsilon": 0.5}
    one = configurations(_spec(axes={"agent": ["qlearning", "explore"], "qlearning.alpha": [0.2, 0.4]}))
    assert [c.label for c in one] == ["qlearning alpha=0.2", "qlearning alpha=0.4", "explore"]


@pytest.mark.parametrize(
    ("axes", "message"),
    [
        ({"gamma": [0.9]}, "give at least one agent"),
        ({"agent": ["nope"]}, "unknown agent"),
        ({"agent": ["rmax"], "epsilon": [0.1]}, "no environment field nor a hyperparameter of rmax"),
        ({"agent": ["rmax"], "qlearning.epsilon": [0.1]}, "not among the agents"),
        ({"agent": ["qlearning"], "epsilon": [0.1, 0.1]}, "repeats a value"),
        ({"agent": ["qlearning"], "epsilon": [0.1], "qlearning.epsilon": [0.2]}, "two grid axes"),
        ({"agent": ["qlearning"], "friction_scale": [1, 1.0]}, "are the same configuration"),
    ],
)
def test_a_bad_grid_is_refused_before_any_cell_runs(axes: dict, message: str) -> None:
    with pytest.raises(CrawlerError, match=message):
        configurations(_spec(axes=axes))


def test_a_grid_file_gives_axes_and_settings(tmp_path: Path) -> None:
    path = tmp_path / "grid.toml"
    path.write_text('seeds = 3\ndecisions = 500\n[grid]\nagent = ["qlearning"]\nepsilon = [0.1, 0.3]\n')
    axes, settings = read_grid_file(path)
    assert axes == {"agent": ["qlearning"], "epsilon": [0.1, 0.3]} and settings == {"seeds": 3, "decisions": 500}
    for text, message in (
        ("budget = 3\n", "unknown key"),
        ("[grid]\nqlearning.epsilon = [0.1]\n", "quote a dotted name"),
        ("[grid]\nfriction_scale = [true]\n", "a number or a name"),
        ("[grid]\nepsilon = [1979-05-27]\n", "a number or a name"),
        ("[grid\n", "not valid TOML"),
    ):
        path.write_text(text)
        with pytest.raises(CrawlerError, match=message):
            read_grid_file(path)


# --- the table and resume ---
@pytest.mark.slow
def test_a_resumed_sweep_runs_only_the_cells_not_in_its_table(tmp_path: Path) -> None:
    table_file = tmp_path / "results.csv"
    first = run_sweep(_spec(seeds=[0]), ResultsTable(table_file), Backend(), _yardstick)
    assert first.resumed == 0 and len(first.results) == 4
    ran: list[tuple[str, int]] = []
    # A crash mid-append leaves a partial last line: it never counted, and opening the table cuts it off.
    with open(table_file, "a") as handle:
        handle.write("0123456789abcdef,qlearning gamma=0.8,qlear")
    second = run_sweep(
        _spec(), ResultsTable(table_file), Backend(), _yardstick, on_result=lambda r: ran.append((r.label, r.seed))
    )
    assert second.resumed == 4
    assert ran == [("qlearning gamma=0.8", 1), ("qlearning gamma=0.9", 1), ("rmax gamma=0.8", 1), ("rmax gamma=0.9", 1)]
    rows = list(csv.DictReader(table_file.open()))
    assert len(rows) == 8 and len({row["cell_id"] for row in rows}) == 8
    # The table alone rebuilds every result, curves included.
    again = run_sweep(_spec(), ResultsTable(table_file), Backend(), _yardstick)
    assert again.resumed == 8
    assert [_fields(r) for r in again.results] == [_fields(r) for r in second.results]
    assert [(r.label, r.seed) for r in second.results][:2] == [("qlearning gamma=0.8", 0), ("qlearning gamma=0.8", 1)]


def test_a_damaged_table_row_is_one_clear_error(tmp_path: Path) -> None:
    table_file = tmp_path / "results.csv"
    run_sweep(_spec(seeds=[0], axes={"agent": ["qlearning"]}), ResultsTable(table_file), Backend(), _yardstick)
    text = table_file.read_text().replace(",qlearning,0,300,", ",qlearning,7,300,")  # the seed no longer matches
    table_file.write_text(text)
    with pytest.raises(CrawlerError, match="line 2: the row disagrees with its own configuration"):
        ResultsTable(table_file)
    table_file.write_text(text.replace(",qlearning,7,300,", ",qlearning,0,300,").replace('""speeds""', '""speedz""'))
    with pytest.raises(CrawlerError, match="line 2: a damaged row"):
        ResultsTable(table_file)


# --- backends ---
@pytest.mark.slow
@pytest.mark.needs("ray")
def test_the_local_pool_and_ray_give_identical_cells() -> None:
    spec = _spec(axes={"agent": ["qlearning", "rmax"], "friction_scale": [0.8, 1.0]}, seeds=[3])
    serial = run_sweep(spec, _table(), Backend(), _yardstick)
    pool = run_sweep(spec, _table(), Backend("local", jobs=2), _yardstick)
    on_ray = run_sweep(spec, _table(), Backend("ray", jobs=2), _yardstick)
    assert [_fields(r) for r in pool.results] == [_fields(r) for r in serial.results]
    assert [_fields(r) for r in on_ray.results] == [_fields(r) for r in serial.results]
    assert {r.yardstick for r in serial.results} == {0.8 * YARDSTICK, YARDSTICK}  # each robot its own


@pytest.mark.slow
@pytest.mark.needs("ray")
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_stop_ends_a_ray_sweep_with_130_or_143_and_keeps_the_table(tmp_path: Path, signum: int, code: int) -> None:
    # ray.init installs a SIGTERM handler of its own (exit 15), and Ray calls Python's handlers inside its C++
    # wait, where an exception breaks it (a SystemError traceback): the backend defers stops around both.
    output = tmp_path / "sweep"
    endless = [*SLOW_CELLS, "--decisions", "1000000"]  # still training when the signal comes, however fast
    process = _sweep_process(*endless, "--backend", "ray", "--jobs", "2", "--output-dir", str(output), cwd=tmp_path)
    try:
        wait_for(lambda: (output / "results.csv").exists(), 120, "the results table", process)
        wait_for(lambda: _ray_tasks_running(process.pid), 120, "Ray running the first cells", process)
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == code, stderr
    assert "Traceback" not in stderr and "rerun the same command to go on" in stderr


def _table() -> ResultsTable:
    import tempfile

    return ResultsTable(Path(tempfile.mkdtemp(prefix="sweep-table-")) / "results.csv")


def _children(pid: int) -> list[int]:
    """The pool's worker processes of `pid` (spawned: their command line runs multiprocessing's spawn_main)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and "spawn_main" in cmdline:
            found.append(int(entry.name))
    return found


def _sweep_process(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "crawler.cli", "sweep", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _ray_tasks_running(pid: int) -> bool:
    """A Ray worker started by `pid` runs a task (Ray titles a worker `ray::IDLE`, or `ray::` and the task)."""
    return any(command.startswith("ray::") and "IDLE" not in command for command in descendants(pid).values())


def _into_their_cells(pid: int) -> bool:
    """Both pool workers of `pid` have used 1 s of CPU: imports take about 0.5 s, a cell here about 2 s."""
    workers = _children(pid)
    return len(workers) == 2 and all(cpu_seconds(worker) >= 1.0 for worker in workers)


# Two cells of a few seconds each (2 s at 2,000 decisions/s): long enough to be killed or stopped mid-cell.
SLOW_CELLS = ["--grid", "agent=qlearning", "--seeds", "2", "--decisions", "4000", "--eval-interval", "1000", *SMALL]


def _disturbed_sweep(
    tmp_path: Path, disturb: Callable[[subprocess.Popen], None], timeout: float
) -> tuple[int, str, Path]:
    """SLOW_CELLS swept on 2 workers, disturbed by `disturb(process)` once both are into their cells: the exit
    code, stderr and the study folder."""
    output = tmp_path / "sweep"
    process = _sweep_process(*SLOW_CELLS, "--jobs", "2", "--output-dir", str(output), cwd=tmp_path)
    try:
        wait_for(lambda: _into_their_cells(process.pid), 120, "two workers into their first cells", process)
        disturb(process)
        _, stderr = process.communicate(timeout=timeout)
    finally:
        process.kill()
    return process.returncode, stderr, output


@pytest.mark.slow
def test_a_killed_worker_is_retried_and_the_table_holds_each_cell_once(tmp_path: Path) -> None:
    code, stderr, output = _disturbed_sweep(
        tmp_path, lambda process: os.kill(_children(process.pid)[0], signal.SIGKILL), timeout=240
    )
    assert code == 0, stderr
    assert "a worker died" in stderr and "Traceback" not in stderr
    rows = list(csv.DictReader((output / "results.csv").open()))
    assert sorted(int(row["seed"]) for row in rows) == [0, 1]  # each cell once, none lost
    # A retried cell gives what an undisturbed run gives: the physics and the agent are deterministic.
    reference = run_sweep(
        SweepSpec({"agent": ["qlearning"]}, [0, 1], 4000, 1000, env_config=SMALL_ENV),
        _table(),
        Backend(),
        lambda _: float(rows[0]["yardstick_m_per_decision"]),
    )
    by_seed = {int(row["seed"]): row for row in rows}
    for result in reference.results:
        assert float(by_seed[result.seed]["cumulative_regret_m"]) == result.cumulative_regret


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_with_130_and_a_rerun_goes_on(tmp_path: Path) -> None:
    code, stderr, output = _disturbed_sweep(tmp_path, lambda process: process.send_signal(signal.SIGINT), timeout=30)
    assert code == 130, stderr
    assert "Traceback" not in stderr and "rerun the same command to go on" in stderr
    assert main(["sweep", *SLOW_CELLS, "--jobs", "1", "--output-dir", str(output)]) == 0
    rows = list(csv.DictReader((output / "results.csv").open()))
    assert sorted(int(row["seed"]) for row in rows) == [0, 1]


# --- tuning ---
@pytest.mark.slow
def test_tuning_chooses_on_tuning_seeds_and_reports_on_fresh_ones(tmp_path: Path) -> None:
    spec = _spec(axes={"agent": ["qlearning", "rmax"], "gamma": [0.5, 0.9]}, seeds=[2, 3], decisions=400)
    outcome = tune(spec, [0, 1], ResultsTable(tmp_path / "results.csv"), Backend(), _yardstick)
    assert {r.seed for r in outcome.tuning.results} == {0, 1}
    assert {r.seed for r in outcome.fresh.results} == {2, 3}
    assert outcome.budget == {"qlearning": 2 * 2 * 400, "rmax": 2 * 2 * 400}
    summaries = {s.label: s for s in outcome.tuning.comparison().summaries}
    for agent, chosen in outcome.chosen.items():
        scores = [(s.stable_median, s.regret_median) for s in summaries.values() if s.agent == agent]
        assert (summaries[chosen.label].stable_median, summaries[chosen.label].regret_median) == min(scores)
    assert [c.label for c in outcome.fresh.configurations] == [c.label for c in outcome.chosen.values()]
    with pytest.raises(CrawlerError, match="same number of configurations per agent"):
        tune(_spec(axes={"agent": ["qlearning", "rmax"], "epsilon": [0.1, 0.2]}), [5], _table(), Backend(), _yardstick)
    with pytest.raises(CrawlerError, match="on one robot"):
        tune(_spec(axes={"agent": ["rmax"], "friction_scale": [0.8, 1.0]}), [5], _table(), Backend(), _yardstick)
    with pytest.raises(CrawlerError, match="must not include tuning seeds"):
        tune(spec, [2], _table(), Backend(), _yardstick)


@pytest.mark.slow
def test_sweep_tune_from_the_command_line_writes_its_reports(tmp_path: Path) -> None:
    output = tmp_path / "tuned"
    args = ["sweep", "--tune", "--tune-seeds", "1", "--seeds", "1", "--decisions", "300", "--jobs", "1"]
    args += ["--grid", "agent=qlearning,explore", "--grid", "gamma=0.8,0.9", *SMALL, "--output-dir", str(output)]
    assert main(args) == 0
    tuning = (output / "tuning.md").read_text()
    assert "tuning budget (decisions) qlearning 600, explore 600" in tuning and tuning.count("| **") == 2
    assert (output / "sensitivity.png").stat().st_size > 10_000 and (output / "curves.png").exists()
    assert "| qlearning gamma=" in (output / "summary.md").read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--grid", "agent"], "--grid takes NAME=V1,V2"),
        (["--grid", "agent=rmax", "--grid", "epsilon=0.1"], "no environment field nor a hyperparameter"),
        (["--grid", "agent=rmax", "--address", "auto"], "--address joins a Ray cluster"),
        pytest.param(
            ["--grid", "agent=rmax", "--backend", "ray", "--address", "127.0.0.1:9"],
            "no Ray cluster answers",
            marks=pytest.mark.needs("ray"),
        ),
        pytest.param(
            ["--grid", "agent=rmax", "--backend", "ray", "--address", "head"],
            "--address takes auto",
            marks=pytest.mark.needs("ray"),
        ),
        (["--grid", "agent=qlearning", "--grid", "epsilon=2"], "epsilon"),
        (["--grid-file", "missing.toml"], "cannot read"),
        (["--grid", "agent=qlearning,rmax", "--grid", "epsilon=0.1,0.2", "--tune"], "same number of configurations"),
        (
            ["--grid", "agent=qlearning,rmax", "--grid", "mass_scale=1,2", "--tune"],
            "--tune compares agents on one robot",
        ),
        (["--grid", "agent=qlearning", "--sensitivity", "gama"], "--sensitivity takes one or two grid axes"),
    ],
)
def test_bad_sweep_input_is_one_line_and_exit_2(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    code = main(["sweep", *args, "--seeds", "1", "--decisions", "100", *SMALL, "--output-dir", str(tmp_path / "o")])
    error = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(error) == 1 and message in error[0], error
    assert not (tmp_path / "o").exists()  # refused before the folder


def test_one_writer_per_sweep_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from crawler.runs.folder import FolderLock

    output = tmp_path / "sweep"
    output.mkdir()
    ResultsTable(output / "results.csv")  # a folder to resume
    held = FolderLock.take(output)
    try:
        code = main(
            ["sweep", "--grid", "agent=rmax", "--seeds", "1", "--decisions", "100", *SMALL, "--output-dir", str(output)]
        )
    finally:
        held.release()
    assert code == 2 and "in use by another crawler" in capsys.readouterr().err


def test_a_script_without_a_main_guard_gets_told_why_its_workers_die(tmp_path: Path) -> None:
    # Spawned workers import the script again, which starts the pool again inside them: they die at once.
    script = tmp_path / "unguarded.py"
    script.write_text(
        "from crawler.envs import EnvConfig\n"
        "from crawler.studies import Backend, ResultsTable, SweepSpec, run_sweep\n"
        "spec = SweepSpec({'agent': ['qlearning']}, [0, 1], 100, env_config=EnvConfig(arm_buckets=5, hand_buckets=7))\n"
        "run_sweep(spec, ResultsTable('t/results.csv'), Backend('local', 2), lambda env: 0.01)\n"
    )
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    # The workers' own pools leak semaphores as they die, and Python's resource tracker may say so after the
    # error: its warnings are not the script's last word.
    lines = [line for line in result.stderr.splitlines() if "resource_tracker" not in line]
    assert result.returncode != 0 and 'if __name__ == "__main__"' in lines[-1], result.stderr[-2000:]


def test_each_cell_reports_where_its_time_went() -> None:
    # What `crawler bench --sweep` splits a backend's wall time with: each cell in its worker, then here.
    spec = _spec(axes={"agent": ["qlearning", "rmax"]}, seeds=[0])
    for backend in (Backend(), Backend("local", jobs=2)):
        times: dict[int, TaskTimes] = {}
        began = time.monotonic()
        run_sweep(spec, _table(), backend, _yardstick, on_times=times.__setitem__)
        assert sorted(times) == [0, 1]
        for cell in times.values():
            assert began < cell.began < cell.ended <= cell.received <= cell.kept < time.monotonic()
            assert cell.cpu > 0 and (cell.worker == os.getpid()) == (backend.jobs == 1)


def test_cell_ids_are_those_of_earlier_tables() -> None:
    # Ids computed by b39e36c's code (before RunConfig.env became env_config): a table written then is resumed,
    # not trained again.
    assert cell_id(RunConfig(agent="qlearning", decisions=100, seed=0), 0.9, 0.01) == "343dd8700acbe16d"
    small = RunConfig(agent="qlearning", decisions=100, seed=0, env_config=EnvConfig(arm_buckets=5, hand_buckets=7))
    assert cell_id(small, 0.9, 0.01) == "53f4010185f5d87f"
