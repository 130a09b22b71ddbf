"""The engine behind every study: many (configuration, seed) cells, each one `TrainingRun` of the one loop,
measured into a `SeedResult`; run in this process, a pool of worker processes or on Ray (`backends`).
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crawler.envs.gaits import beats_yardstick, policy_gait, steady_speed
from crawler.errors import CrawlerError
from crawler.runs import RunConfig, TrainingRun, decisions_to_forward, decisions_to_stable
from crawler.stopping import Stopped
from crawler.studies.backends import Backend, run_tasks


@dataclass
class SeedResult:
    """One agent trained with one seed: the numbers in the CSV and the learning curve for the plot."""

    agent: str
    seed: int
    decisions: int  # the budget
    yardstick: float  # metres per decision: the optimal speed of this cell's robot
    decisions_to_stable: int | None  # first evaluation from which greedy speed stays >= threshold · yardstick
    reached: bool
    decisions_to_forward: int | None  # first evaluation with greedy speed > FORWARD_SPEED
    final_speed: float  # metres per decision, greedy speed at the last evaluation
    final_fraction: float  # final_speed / yardstick
    cumulative_regret: float  # metres: decisions · yardstick − Σ rewards
    decisions_per_second: float  # wall clock of the training loop (evaluations included)
    divergences: int
    # The gait the final greedy policy settles into from the middle state, and its steady-window speed (the
    # yardstick's window): what is compared with the yardstick, and fed back to the oracle if it is faster.
    final_gait: dict[str, Any] = field(default_factory=dict)
    final_gait_speed: float = float("nan")
    # The final greedy policy, an action per state: what `crawler replay STUDY_DIR --agent A --seed N` replays.
    final_policy: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int8), repr=False)
    curve_decisions: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int), repr=False)
    curve_speeds: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # metres per decision
    curve_regret: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # metres
    curve_reward: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # cumulative, metres
    label: str = ""  # the configuration's name in a study's tables (the agent's name in a comparison)
    config: RunConfig | None = field(default=None, repr=False)  # what ran: a study table's row keeps all of it

    def __post_init__(self) -> None:
        self.label = self.label or self.agent

    @property
    def decisions_before(self) -> int:
        """Decisions a warm start's source took (0 for a cold start): `decisions_to_stable`, `decisions_to_forward`
        and `curve_decisions` count them too."""
        return self.config.decisions_before if self.config is not None else 0

    @property
    def total_decisions(self) -> int:
        """The budget with the warm start's decisions: what a seed that never got there counts as."""
        return self.decisions + self.decisions_before

    def run_config(self) -> RunConfig:
        """The configuration the cell ran (every row a table reads back carries it), else a `CrawlerError`."""
        if self.config is None:
            raise CrawlerError("a result without its run configuration cannot enter a table")
        return self.config

    @property
    def above_yardstick(self) -> bool:
        """The final gait, over the yardstick's steady window, is faster than the yardstick: the oracle missed
        it, and `crawler optimal --candidate` can take it."""
        return beats_yardstick(self.final_gait_speed, self.yardstick)


def run_cell(
    config: RunConfig, yardstick: float, threshold: float = 0.9, checkpoint_file: str | None = None
) -> SeedResult:
    """Train `config` through the one loop and measure it against `yardstick` (top level, so it pickles); the
    finished run's checkpoint goes to `checkpoint_file` when given (a later study can start warm from it)."""
    run = TrainingRun.from_config(config, optimal_speed=yardstick)
    try:
        start = time.perf_counter()
        completed = run.run()
        seconds = time.perf_counter() - start
        if not completed:  # a stop signal cut an evaluation short: the cell has no result, and the study stops
            raise Stopped(run.stop_signal or signal.SIGINT)
        if checkpoint_file is not None:
            run.save_checkpoint(Path(checkpoint_file))
        return _seed_result(run, config, yardstick, threshold, seconds)
    finally:
        run.close()


def _seed_result(run: TrainingRun, config: RunConfig, yardstick: float, threshold: float, seconds: float) -> SeedResult:
    final_policy = run.greedy_policy()
    final_gait = policy_gait(run.eval_env, final_policy)
    final_gait_speed = steady_speed(run.eval_env, final_gait)
    rows = run.evaluations
    # A warm start's source counts: the curve and the decisions to a gait run on from the decisions it took.
    before = config.decisions_before
    curve_decisions = np.array([row.decision + before for row in rows], dtype=int)
    curve_speeds = np.array([row.greedy_speed for row in rows], dtype=float)
    curve_regret = np.array([row.cumulative_regret for row in rows], dtype=float)
    stable = decisions_to_stable(curve_decisions, curve_speeds, threshold * yardstick)
    final_speed = float(curve_speeds[-1]) if len(rows) else float("nan")
    return SeedResult(
        agent=config.agent,
        seed=config.seed,
        decisions=config.decisions,
        yardstick=yardstick,
        decisions_to_stable=stable,
        reached=stable is not None,
        decisions_to_forward=decisions_to_forward(curve_decisions, curve_speeds),
        final_speed=final_speed,
        final_fraction=final_speed / yardstick,
        # From the rewards themselves: the budget need not be a multiple of the evaluation interval.
        cumulative_regret=run.regret(),
        decisions_per_second=config.decisions / seconds if seconds > 0 else float("inf"),
        divergences=run.env.divergences,
        final_gait=final_gait.to_json(),
        final_gait_speed=final_gait_speed,
        final_policy=final_policy.astype(np.int8),
        curve_decisions=curve_decisions,
        curve_speeds=curve_speeds,
        curve_regret=curve_regret,
        curve_reward=np.array([row.cumulative_reward for row in rows], dtype=float),
        config=config,
    )


def run_cells(
    configs: Sequence[RunConfig],
    yardstick: float | Sequence[float],
    threshold: float = 0.9,
    jobs: int = 1,
    on_result: Callable[[SeedResult], None] | None = None,
    backend: Backend | None = None,
) -> list[SeedResult]:
    """Every cell's result, in the order of `configs`, measured against `yardstick` (one for all, or one per
    config); `jobs` > 1 runs them in spawned worker processes, `backend` anywhere else.

    Each cell is deterministic, so the results do not depend on `jobs` or the backend. `on_result` is called
    in this process as each cell finishes (in completion order). The loop pins BLAS to one thread.
    """
    backend = backend or Backend(jobs=jobs)
    yardsticks = [yardstick] * len(configs) if isinstance(yardstick, int | float) else list(yardstick)
    results: list[SeedResult | None] = [None] * len(configs)

    def keep(index: int, result: SeedResult) -> None:
        results[index] = result
        if on_result is not None:
            on_result(result)

    run_tasks(run_cell, [(c, y, threshold) for c, y in zip(configs, yardsticks, strict=True)], backend, keep)
    finished = [result for result in results if result is not None]
    assert len(finished) == len(results)  # run_tasks delivers every cell's result, or raises
    return finished
