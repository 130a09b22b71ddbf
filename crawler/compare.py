"""Agents × seeds comparisons, the engine behind `crawler compare`: every seed is one `TrainingRun`.

Per seed it measures how soon the greedy gait becomes stable near the yardstick (the optimal speed), its final
speed, regret and throughput; per agent it summarises with medians, bootstrap and Wilson intervals, and writes
a CSV, a rich table, a Markdown table and a two-panel learning-curve plot.
"""

from __future__ import annotations

import csv
import dataclasses
import inspect
import math
import multiprocessing
import os
import signal
import time
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rich.table import Table

from crawler.errors import CrawlerError
from crawler.experiment import EnvConfig, RunConfig, TrainingRun, make_agent_for

FORWARD_SPEED = 0.0005  # metres per decision: a greedy gait faster than this counts as crawling forward
CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0  # fixed so that the same results always give the same intervals
# BLAS pools in every worker would oversubscribe the cores; the tables are small enough for one thread.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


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
    curve_decisions: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int), repr=False)
    curve_speeds: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # metres per decision
    curve_regret: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)  # metres


CSV_COLUMNS = [
    "agent",
    "seed",
    "decisions",
    "yardstick_m_per_decision",
    "threshold_fraction",
    "decisions_to_stable",
    "reached",
    "decisions_to_forward",
    "final_speed_m_per_decision",
    "final_fraction_of_optimal",
    "cumulative_regret_m",
    "decisions_per_second",
    "divergences",
]


def decisions_to_stable(decisions: np.ndarray, speeds: np.ndarray, target: float) -> int | None:
    """First evaluation decision from which every later greedy speed is >= target; None if the last is below."""
    first = None
    # Walk back from the end: the answer is the start of the final run of evaluations at or above target.
    for decision, speed in zip(decisions[::-1], speeds[::-1], strict=True):
        if not speed >= target:  # NaN counts as below
            break
        first = int(decision)
    return first


def decisions_to_forward(decisions: np.ndarray, speeds: np.ndarray, speed: float = FORWARD_SPEED) -> int | None:
    """First evaluation decision whose greedy speed exceeds `speed`, or None."""
    above = np.flatnonzero(np.asarray(speeds) > speed)
    return int(decisions[above[0]]) if len(above) else None


def run_seed(
    agent: str,
    seed: int,
    decisions: int,
    yardstick: float,
    env: EnvConfig,
    hyperparameters: dict[str, Any],
    eval_interval: int,
    threshold: float = 0.9,
) -> SeedResult:
    """Train one agent with one seed through `TrainingRun` and measure it (top level, so it pickles)."""
    config = RunConfig(
        agent=agent,
        decisions=decisions,
        seed=seed,
        eval_interval=eval_interval,
        hyperparameters=dict(hyperparameters),
        env=dataclasses.replace(env),
    )
    run = TrainingRun(config, optimal_speed=yardstick)
    try:
        start = time.perf_counter()
        run.run()
        seconds = time.perf_counter() - start
    finally:
        run.close()
    rows = run.evaluations
    curve_decisions = np.array([row.decision for row in rows], dtype=int)
    curve_speeds = np.array([row.greedy_speed for row in rows], dtype=float)
    curve_regret = np.array([row.cumulative_regret for row in rows], dtype=float)
    stable = decisions_to_stable(curve_decisions, curve_speeds, threshold * yardstick)
    final_speed = float(curve_speeds[-1]) if len(rows) else float("nan")
    return SeedResult(
        agent=agent,
        seed=seed,
        decisions=decisions,
        decisions_to_stable=stable,
        reached=stable is not None,
        decisions_to_forward=decisions_to_forward(curve_decisions, curve_speeds),
        final_speed=final_speed,
        final_fraction=final_speed / yardstick,
        # From the rewards themselves: the budget need not be a multiple of the evaluation interval.
        cumulative_regret=float(decisions * yardstick - run.rewards[:decisions].sum()),
        decisions_per_second=decisions / seconds if seconds > 0 else float("inf"),
        divergences=run.env.divergences,
        curve_decisions=curve_decisions,
        curve_speeds=curve_speeds,
        curve_regret=curve_regret,
    )


# --- statistics ---
def wilson_interval(successes: int, trials: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion; (NaN, NaN) with no trials."""
    if trials <= 0:
        return float("nan"), float("nan")
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    # Clamp rounding noise: at 0 or n successes one end is exactly 0 or 1.
    return max(0.0, centre - half), min(1.0, centre + half)


def _bootstrap_random(seed: int) -> dict[str, Any]:
    """scipy >= 1.15 takes `rng`; older versions only `random_state`."""
    import scipy.stats

    name = "rng" if "rng" in inspect.signature(scipy.stats.bootstrap).parameters else "random_state"
    return {name: np.random.default_rng(seed)}


def median_ci(
    values: np.ndarray | list[float], confidence: float = CONFIDENCE, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float, float]:
    """Median with a percentile-bootstrap confidence interval over axis 0: (median, low, high).

    Degenerate samples need no resampling: no values give NaNs, one value or identical values give that value.
    With more than one column (axis 1) each column gets its own median and interval (used for the curves).
    """
    data = np.asarray(values, dtype=float)
    if data.shape[0] == 0:
        nan = np.full(data.shape[1:], np.nan) if data.ndim > 1 else float("nan")
        return nan, nan, nan
    median = np.median(data, axis=0)
    constant = np.all(data == data[0], axis=0)
    if data.shape[0] == 1 or np.all(constant):
        return _scalar(median), _scalar(median), _scalar(median)
    from scipy.stats import bootstrap

    with warnings.catch_warnings():
        # Constant columns of a curve (all seeds still at zero) are handled below; their warnings are noise.
        warnings.simplefilter("ignore")
        result = bootstrap(
            (data,),
            np.median,
            n_resamples=BOOTSTRAP_RESAMPLES,
            confidence_level=confidence,
            method="percentile",
            axis=0,
            vectorized=True,
            **_bootstrap_random(seed),
        )
    low = np.where(constant, median, result.confidence_interval.low)
    high = np.where(constant, median, result.confidence_interval.high)
    return _scalar(median), _scalar(low), _scalar(high)


def _scalar(value: Any) -> Any:
    array = np.asarray(value, dtype=float)
    return float(array) if array.ndim == 0 else array


@dataclass
class AgentSummary:
    """One agent over all its seeds.

    Budget-capped seeds (never stable) enter `stable_median` and its interval as the budget, so the median is
    conservative (a lower bound on the true median) and is itself capped once half the seeds are; the same
    holds for `forward_median`.
    """

    agent: str
    seeds: int
    budget: int
    threshold: float
    reached: int
    reached_fraction: float
    reached_ci: tuple[float, float]  # Wilson
    stable_median: float  # decisions
    stable_ci: tuple[float, float]  # bootstrap
    final_fraction_median: float
    regret_median: float  # metres
    regret_ci: tuple[float, float]
    forward_median: float  # decisions
    decisions_per_second_median: float

    @property
    def stable_capped(self) -> bool:
        return self.stable_median >= self.budget

    @classmethod
    def of(cls, agent: str, results: list[SeedResult], threshold: float) -> AgentSummary:
        budget = max(r.decisions for r in results)
        stable = [r.decisions_to_stable if r.decisions_to_stable is not None else r.decisions for r in results]
        forward = [r.decisions_to_forward if r.decisions_to_forward is not None else r.decisions for r in results]
        reached = sum(r.reached for r in results)
        stable_median, stable_low, stable_high = median_ci(stable)
        regret_median, regret_low, regret_high = median_ci([r.cumulative_regret for r in results])
        return cls(
            agent=agent,
            seeds=len(results),
            budget=budget,
            threshold=threshold,
            reached=reached,
            reached_fraction=reached / len(results),
            reached_ci=wilson_interval(reached, len(results)),
            stable_median=stable_median,
            stable_ci=(stable_low, stable_high),
            final_fraction_median=float(np.median([r.final_fraction for r in results])),
            regret_median=regret_median,
            regret_ci=(regret_low, regret_high),
            forward_median=float(np.median(forward)),
            decisions_per_second_median=float(np.median([r.decisions_per_second for r in results])),
        )


# --- the comparison ---
@dataclass
class Comparison:
    """Seed results ordered by (agent, seed) as given, and one summary per agent."""

    results: list[SeedResult]
    summaries: list[AgentSummary]
    yardstick: float
    threshold: float

    def write_csv(self, path: Path | str) -> None:
        """One row per seed; empty cells where a seed never reached the mark."""
        with open(path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(CSV_COLUMNS)
            for r in self.results:
                writer.writerow(
                    [
                        r.agent,
                        r.seed,
                        r.decisions,
                        repr(self.yardstick),
                        repr(self.threshold),
                        "" if r.decisions_to_stable is None else r.decisions_to_stable,
                        int(r.reached),
                        "" if r.decisions_to_forward is None else r.decisions_to_forward,
                        repr(r.final_speed),
                        repr(r.final_fraction),
                        repr(r.cumulative_regret),
                        repr(r.decisions_per_second),
                        r.divergences,
                    ]
                )

    def _rows(self) -> Iterator[list[str]]:
        for s in self.summaries:
            low, high = s.reached_ci
            capped = "≥" if s.stable_capped else ""
            stable = f"{capped}{s.stable_median:,.0f} [{s.stable_ci[0]:,.0f}, {s.stable_ci[1]:,.0f}]"
            yield [
                s.agent,
                f"{s.reached}/{s.seeds} [{low:.2f}, {high:.2f}]",
                stable,
                _percent(s.final_fraction_median),
                f"{s.regret_median:.2f} [{s.regret_ci[0]:.2f}, {s.regret_ci[1]:.2f}]",
                f"{s.decisions_per_second_median:,.0f}",
            ]

    def _headers(self) -> list[str]:
        percent = f"{100 * self.threshold:.0f} %"
        return [
            "agent",
            f"reached {percent} [Wilson 95 % CI]",
            f"median decisions to stable {percent} [95 % CI]",
            "final % of optimal (median)",
            "regret m (median) [95 % CI]",
            "decisions/s",
        ]

    def table(self) -> Table:
        """The per-agent summary as a rich table."""
        table = Table(title=f"yardstick {1000 * self.yardstick:.2f} mm/decision")
        for i, header in enumerate(self._headers()):
            table.add_column(header, justify="left" if i == 0 else "right")
        for row in self._rows():
            table.add_row(*row)
        return table

    def to_markdown(self) -> str:
        """The summary as a Markdown table with a note on how to read it (for the README's Results)."""
        headers = self._headers()
        lines = ["| " + " | ".join(headers) + " |", "|" + "|".join(["---"] + ["---:"] * (len(headers) - 1)) + "|"]
        lines += ["| " + " | ".join(row) + " |" for row in self._rows()]
        seeds = ", ".join(sorted({str(s.seeds) for s in self.summaries}))
        budgets = ", ".join(f"{s.agent} {s.budget:,}" for s in self.summaries)
        lines += [
            "",
            f'{seeds} seeds per agent; budgets (decisions): {budgets}. "Stable" = the greedy policy stays at or '
            f"above {100 * self.threshold:.0f} % of the yardstick ({1000 * self.yardstick:.2f} mm/decision) at "
            "every later evaluation. Seeds that never get there count as the budget, so the medians are "
            "conservative (≥ marks a capped median). Intervals: percentile bootstrap of the median, Wilson for "
            "the fraction reached. Regret = decisions · yardstick − distance travelled.",
        ]
        return "\n".join(lines) + "\n"

    def plot(self, path: Path | str) -> None:
        """PNG: fraction of optimal speed (left) and cumulative regret (right) vs decisions, median and 95 % band."""
        import matplotlib
        from matplotlib.figure import Figure

        # A bare Figure renders with Agg and leaves pyplot's global state (and the user's backend) alone.
        figure = Figure(figsize=(12, 4.5), layout="constrained")
        speed_axis, regret_axis = figure.subplots(1, 2)
        colours = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
        for index, summary in enumerate(self.summaries):
            colour = colours[index % len(colours)]
            results = [r for r in self.results if r.agent == summary.agent and len(r.curve_decisions)]
            if not results:
                continue
            # Seeds of one agent share budget and interval; truncate to the shortest to be safe.
            length = min(len(r.curve_decisions) for r in results)
            x = results[0].curve_decisions[:length]
            fractions = np.array([r.curve_speeds[:length] / self.yardstick for r in results])
            regrets = np.array([r.curve_regret[:length] for r in results])
            for axis, data in ((speed_axis, fractions), (regret_axis, regrets)):
                median, low, high = median_ci(data)
                axis.plot(x, median, color=colour, label=f"{summary.agent} (n={len(results)})")
                axis.fill_between(x, low, high, color=colour, alpha=0.2, linewidth=0)
        speed_axis.axhline(
            self.threshold,
            color="grey",
            linestyle="--",
            linewidth=1,
            label=f"{100 * self.threshold:.0f} % threshold",
        )
        speed_axis.set(xlabel="decisions", ylabel="greedy speed / optimal", title="Fraction of optimal speed")
        regret_axis.set(xlabel="decisions", ylabel="cumulative regret (m)", title="Cumulative regret")
        for axis in (speed_axis, regret_axis):
            axis.grid(alpha=0.3)
            axis.legend(loc="best", fontsize="small")
        figure.suptitle("median over seeds, band = 95 % bootstrap CI of the median", fontsize="small")
        figure.savefig(path, dpi=110)


def _percent(fraction: float) -> str:
    # round() gives an int, so a slightly negative speed prints as "0 %", not "-0 %".
    return f"{round(100 * fraction)} %" if math.isfinite(fraction) else "–"


def _limit_threads() -> None:
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"


def _start_worker() -> None:
    _limit_threads()
    # Ctrl-C is the parent's to handle (it cancels the queue and stops the workers), not each worker's.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def _single_threaded_children() -> Iterator[None]:
    """Set the thread limits in os.environ while workers start (they copy it), then restore it."""
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    _limit_threads()
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def validate_comparison(
    agents: list[str],
    seeds: list[int],
    decisions: int,
    hyperparameters: dict[str, dict],
    eval_interval: int,
    threshold: float,
    jobs: int,
    yardstick: float | None = None,
    env: EnvConfig | None = None,
) -> None:
    """Catch what a user can get wrong, before any worker starts (and, from the CLI, before the oracle runs).

    `yardstick=None` skips its check, for callers that have not solved the oracle yet.
    """
    if not agents:
        raise CrawlerError("give at least one agent to compare")
    if not seeds:
        raise CrawlerError("give at least one seed")
    if len(set(agents)) != len(agents) or len(set(seeds)) != len(seeds):
        raise CrawlerError("agents and seeds must not repeat")
    if yardstick is not None and not (
        isinstance(yardstick, int | float) and math.isfinite(yardstick) and yardstick > 0
    ):
        raise CrawlerError(f"the yardstick (optimal speed) must be a positive number of metres, got {yardstick!r}")
    if not 0 < threshold <= 1:
        raise CrawlerError(f"threshold is a fraction of the optimal speed in (0, 1], got {threshold!r}")
    if not isinstance(jobs, int) or jobs < 1:
        raise CrawlerError(f"jobs must be a positive integer, got {jobs!r}")
    strays = sorted(set(hyperparameters) - set(agents))
    if strays:
        raise CrawlerError(f"hyperparameters given for agent(s) not compared: {', '.join(strays)}")
    if isinstance(decisions, int) and isinstance(eval_interval, int) and 0 < decisions < eval_interval:
        raise CrawlerError(
            f"decisions ({decisions}) must be at least eval_interval ({eval_interval}) to measure a gait"
        )
    for agent in agents:
        RunConfig(agent=agent, decisions=decisions, eval_interval=eval_interval).validate()
    # Out-of-range values and tables too large: the agents' own checks, on the environment to be used.
    environment = (env or EnvConfig()).make()
    try:
        for agent in agents:
            make_agent_for(agent, environment, None, hyperparameters.get(agent, {}))
    finally:
        environment.close()


def compare(
    agents: list[str],
    seeds: list[int],
    decisions: int,
    yardstick: float,
    env: EnvConfig | None = None,
    hyperparameters: dict[str, dict] | None = None,
    eval_interval: int = 100,
    threshold: float = 0.9,
    jobs: int = 1,
    on_result: Callable[[SeedResult], None] | None = None,
) -> Comparison:
    """Train every agent with every seed and summarise; `jobs` > 1 runs seeds in parallel worker processes.

    Each seed is deterministic, so the results do not depend on `jobs`. `on_result` is called in this process as
    each seed finishes (in completion order); the returned results are ordered by (agent, seed) as given.
    """
    env = EnvConfig() if env is None else env
    hyperparameters = hyperparameters or {}
    validate_comparison(agents, seeds, decisions, hyperparameters, eval_interval, threshold, jobs, yardstick, env)
    tasks = [
        (agent, seed, decisions, yardstick, env, hyperparameters.get(agent, {}), eval_interval, threshold)
        for agent in agents
        for seed in seeds
    ]
    results: dict[tuple[str, int], SeedResult] = {}
    if jobs == 1:
        for task in tasks:
            result = run_seed(*task)
            results[(result.agent, result.seed)] = result
            if on_result is not None:
                on_result(result)
    else:
        # Spawned workers: a forked MuJoCo/BLAS state is not safe. Workers start on submit and copy os.environ.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=context, initializer=_start_worker) as pool:
            with _single_threaded_children():
                futures = [pool.submit(run_seed, *task) for task in tasks]
            try:
                for future in as_completed(futures):
                    result = future.result()
                    results[(result.agent, result.seed)] = result
                    if on_result is not None:
                        on_result(result)
            except BaseException:
                # A failed seed or Ctrl-C: do not train the seeds still queued, nor finish the running ones.
                workers = list((getattr(pool, "_processes", None) or {}).values())  # no public way to stop them
                for worker in workers:
                    worker.terminate()
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    ordered = [results[(agent, seed)] for agent in agents for seed in seeds]
    summaries = [AgentSummary.of(agent, [r for r in ordered if r.agent == agent], threshold) for agent in agents]
    return Comparison(results=ordered, summaries=summaries, yardstick=yardstick, threshold=threshold)
