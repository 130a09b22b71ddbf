"""How a sweep scales with its workers, and where each backend's time goes: the same cells on 1 and 2 local
workers and on Ray, each cell's times from its worker (`TaskTimes`), behind `crawler bench --sweep`.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from crawler.envs import EnvConfig
from crawler.errors import CrawlerError
from crawler.oracle import yardstick as yardstick_of
from crawler.studies.backends import Backend, TaskTimes
from crawler.studies.sweep import SweepSpec, run_sweep
from crawler.studies.table import ResultsTable

if TYPE_CHECKING:
    from crawler.studies.sweep import SweepResult, SweepSpec


@dataclass(frozen=True)
class BackendRun:
    """One backend's run of the benchmark sweep: its wall time and where each cell's time went."""

    workers: int
    seconds: float  # wall, from the call until the sweep returned: start-up (pool spawn, `ray.init`) included
    started: float  # time.monotonic() when the sweep was called
    cells: list[TaskTimes]  # one per cell, in the order they finished
    training_seconds: float  # Σ of the cells' training loops (their evaluations included)

    @property
    def start_up(self) -> float:
        """Seconds from the call until the first cell began in a worker (spawn and imports, or `ray.init`)."""
        return min(cell.began for cell in self.cells) - self.started

    @property
    def cell_seconds(self) -> float:
        """Σ of the cells' own wall time in their workers: set-up, training and the final gait's measure."""
        return sum(cell.ended - cell.began for cell in self.cells)

    @property
    def cpu_share(self) -> float:
        """The cells' CPU time over their wall time: 1 when each running cell had a core to itself, less when
        other processes took the cores (then the wall times measure them, not the engine)."""
        return sum(cell.cpu for cell in self.cells) / self.cell_seconds

    @property
    def row_seconds(self) -> float:
        """Mean seconds the parent spent on a cell's result once it arrived (its table row, fsynced)."""
        return float(np.mean([cell.kept - cell.received for cell in self.cells]))

    @property
    def busy(self) -> float:
        """The fraction of wall × workers that the workers spent in cells (1 − overhead)."""
        return self.cell_seconds / (self.seconds * self.workers)

    @property
    def overhead_per_cell(self) -> float:
        """Seconds per cell that the workers held no cell: (wall × workers − Σ cell time) / cells. It holds the
        start-up, the parent's bookkeeping, the hand-over of cells and results, and an uneven tail."""
        return (self.seconds * self.workers - self.cell_seconds) / len(self.cells)


@dataclass(frozen=True)
class SweepScaling:
    """One grid of fixed work timed on the local backend with 1 worker (which runs in this process, as
    `--jobs 1` does) and 2 (a pool), and on a local Ray with 2 CPUs, start-up (pool spawn, `ray.init`)
    included: what a user waits for."""

    agents: tuple[str, ...]
    cells: int
    decisions: int
    runs: dict[str, BackendRun]  # "local 1", "local 2", "ray 2"
    identical: bool  # every backend gave the same per-cell results

    @property
    def seconds(self) -> dict[str, float]:
        return {name: run.seconds for name, run in self.runs.items()}

    @property
    def speedup(self) -> float:
        """How much faster 2 local workers are than 1 (target ≥ 1.8 on 2 cores)."""
        return self.seconds["local 1"] / self.seconds["local 2"]

    @property
    def side_by_side(self) -> float:
        """Σ of the cells' own time on 1 worker over that on 2: below 1 when cells run slower side by side (shared
        caches and memory, a host's hyperthreads, other processes). `speedup` is 2 × the ratio of the two pools'
        `busy` (what the engine loses) × this (what the machine loses)."""
        return self.runs["local 1"].cell_seconds / self.runs["local 2"].cell_seconds

    @property
    def ray_overhead(self) -> float:
        """Ray's extra wall time over the local pool with as many workers (target ≤ 15 %)."""
        return self.seconds["ray 2"] / self.seconds["local 2"] - 1


SWEEP_AGENTS = ("qlearning", "rmax")  # a model-free agent and a planning one (whose linear algebra uses BLAS)


def measure_sweep_scaling(
    cells: int = 40, decisions: int = 2000, agents: tuple[str, ...] = SWEEP_AGENTS, env_config: EnvConfig | None = None
) -> SweepScaling:
    """`cells` cells, `agents` on `cells / len(agents)` seeds each, of `decisions` each, swept on each backend
    into a fresh table, with each cell's times (`TaskTimes`)."""
    if cells % len(agents):
        raise CrawlerError(
            f"--sweep runs {' and '.join(agents)} on the same seeds: give a multiple of {len(agents)} cells, "
            f"not {cells}"
        )
    env_config = env_config or EnvConfig()
    yardstick = yardstick_of(env_config)  # before the clocks start (cached after the first solve)
    spec = SweepSpec({"agent": list(agents)}, list(range(cells // len(agents))), decisions, env_config=env_config)
    backends = {"local 1": Backend("local", 1), "local 2": Backend("local", 2), "ray 2": Backend("ray", 2)}
    runs, results = {}, {}
    for name, backend in backends.items():
        runs[name], swept = _timed_sweep(spec, backend, yardstick)
        results[name] = [(r.cumulative_regret, r.curve_speeds.tolist()) for r in swept.results]
    identical = all(value == results["local 1"] for value in results.values())
    return SweepScaling(tuple(agents), cells, decisions, runs, identical)


def _timed_sweep(spec: SweepSpec, backend: Backend, yardstick: float) -> tuple[BackendRun, SweepResult]:
    """`spec` swept on `backend` into a fresh table, and where its time went."""
    times: list[TaskTimes] = []
    with tempfile.TemporaryDirectory() as folder:
        table = ResultsTable(Path(folder) / "results.csv")
        began = time.monotonic()
        swept = run_sweep(spec, table, backend, lambda _: yardstick, on_times=lambda _, cell: times.append(cell))
        seconds = time.monotonic() - began
    training = sum(r.decisions / r.decisions_per_second for r in swept.results)
    return BackendRun(backend.jobs, seconds, began, times, training), swept
