"""The engine behind every study: many (configuration, seed) cells, each one `TrainingRun` of the one loop,
measured into a `SeedResult`; run in this process or in a pool of worker processes.
"""

from __future__ import annotations

import multiprocessing
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

import numpy as np

from crawler.envs.gaits import policy_gait, steady_speed
from crawler.runs import RunConfig, TrainingRun, decisions_to_forward, decisions_to_stable
from crawler.stopping import Stopped


@dataclass
class SeedResult:
    """One agent trained with one seed: the numbers in the CSV and the learning curve for the plot."""

    agent: str
    seed: int
    decisions: int  # the budget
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
    final_gait: dict = field(default_factory=dict)
    final_gait_speed: float = float("nan")
    curve_decisions: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int), repr=False)
    curve_speeds: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # metres per decision
    curve_regret: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # metres
    curve_reward: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # cumulative, metres


def run_cell(config: RunConfig, yardstick: float, threshold: float = 0.9) -> SeedResult:
    """Train `config` through the one loop and measure it against `yardstick` (top level, so it pickles)."""
    run = TrainingRun.from_config(config, optimal_speed=yardstick)
    try:
        start = time.perf_counter()
        completed = run.run()
        seconds = time.perf_counter() - start
        if not completed:  # a stop signal cut an evaluation short: the cell has no result, and the study stops
            raise Stopped(run.stop_signal or signal.SIGINT)
        return _seed_result(run, config, yardstick, threshold, seconds)
    finally:
        run.close()


def _seed_result(run: TrainingRun, config: RunConfig, yardstick: float, threshold: float, seconds: float) -> SeedResult:
    final_gait = policy_gait(run.eval_env, run.greedy_policy())
    final_gait_speed = steady_speed(run.eval_env, final_gait)
    rows = run.evaluations
    curve_decisions = np.array([row.decision for row in rows], dtype=int)
    curve_speeds = np.array([row.greedy_speed for row in rows], dtype=float)
    curve_regret = np.array([row.cumulative_regret for row in rows], dtype=float)
    stable = decisions_to_stable(curve_decisions, curve_speeds, threshold * yardstick)
    final_speed = float(curve_speeds[-1]) if len(rows) else float("nan")
    return SeedResult(
        agent=config.agent,
        seed=config.seed,
        decisions=config.decisions,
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
        curve_decisions=curve_decisions,
        curve_speeds=curve_speeds,
        curve_regret=curve_regret,
        curve_reward=np.array([row.cumulative_reward for row in rows], dtype=float),
    )


def _start_worker() -> None:
    # Stop signals are the parent's to handle (it cancels the queue and kills the workers), not each worker's.
    for stop_signal in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop_signal, signal.SIG_IGN)


def run_cells(
    configs: Sequence[RunConfig],
    yardstick: float,
    threshold: float = 0.9,
    jobs: int = 1,
    on_result: Callable[[SeedResult], None] | None = None,
) -> list[SeedResult]:
    """Every cell's result, in the order of `configs`; `jobs` > 1 runs them in spawned worker processes.

    Each cell is deterministic, so the results do not depend on `jobs`. `on_result` is called in this process
    as each cell finishes (in completion order). The loop pins BLAS to one thread in every worker.
    """
    results: list[SeedResult | None] = [None] * len(configs)
    if jobs == 1:
        for index, config in enumerate(configs):
            results[index] = run_cell(config, yardstick, threshold)
            if on_result is not None:
                on_result(results[index])  # type: ignore[arg-type]
        return results  # type: ignore[return-value]
    # Spawned workers: a forked MuJoCo/BLAS state is not safe.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(min(jobs, len(configs)), mp_context=context, initializer=_start_worker) as pool:
        futures = {pool.submit(run_cell, config, yardstick, threshold): i for i, config in enumerate(configs)}
        try:
            for future in as_completed(futures):
                result = future.result()
                results[futures[future]] = result
                if on_result is not None:
                    on_result(result)
        except BaseException:
            # A failed cell or Ctrl-C: do not train the cells still queued, nor finish the running ones.
            workers = list((getattr(pool, "_processes", None) or {}).values())  # no public way to stop them
            for worker in workers:
                worker.kill()
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return results  # type: ignore[return-value]
