"""What a comparison reports: one configuration's summary over its seeds (`AgentSummary`, medians and
intervals from `stats`) and the whole comparison (`Comparison`), which `SweepResult.comparison` builds and
`reports` writes out. A comparison is a sweep whose one axis is the agent (`crawler.studies.sweep`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from crawler.envs import EnvConfig
from crawler.runs import RunConfig, prepare
from crawler.studies.cells import SeedResult
from crawler.studies.stats import median_ci, wilson_interval
from learners import JSONScalar

SWEPT = "swept"  # Comparison.hyperparameters' value of a hyperparameter a sweep varies


@dataclass
class AgentSummary:
    """One agent over all its seeds.

    Budget-capped seeds (never stable) enter `stable_median` and its interval as the budget, so the median is
    conservative (a lower bound on the true median) and is itself capped once half the seeds are; the same
    holds for `forward_median`.
    """

    label: str  # the configuration: the agent's name in a comparison, with its settings in a sweep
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
    def of(cls, label: str, results: list[SeedResult], threshold: float) -> AgentSummary:
        """The summary of `results`, all seeds of one configuration, called `label`."""
        budget = max(r.total_decisions for r in results)
        stable = [r.decisions_to_stable if r.decisions_to_stable is not None else r.total_decisions for r in results]
        forward = [r.decisions_to_forward if r.decisions_to_forward is not None else r.total_decisions for r in results]
        reached = sum(r.reached for r in results)
        stable_median, stable_low, stable_high = median_ci(stable)
        regret_median, regret_low, regret_high = median_ci([r.cumulative_regret for r in results])
        return cls(
            label=label,
            agent=results[0].agent,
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
    """Seed results ordered by (configuration, seed) as given, and one summary per configuration (per agent in
    a comparison). `yardstick` is the robot's optimal speed when every result shares one robot, else NaN:
    each result carries its own."""

    results: list[SeedResult]
    summaries: list[AgentSummary]
    yardstick: float
    threshold: float
    env_config: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    # Each agent's hyperparameters as they ran, defaults resolved (for the figure's title and the table's note);
    # SWEPT for one whose values differ per configuration (they are in the labels).
    hyperparameters: dict[str, dict[str, JSONScalar]] = dataclasses.field(default_factory=dict)

    @property
    def above_yardstick(self) -> list[SeedResult]:
        """Runs whose final gait, over the yardstick's steady window, is faster than the yardstick: the
        oracle missed that gait, and `crawler optimal --candidate` can take it."""
        return [r for r in self.results if r.above_yardstick]

    @property
    def yardsticks(self) -> list[float]:
        return sorted({r.yardstick for r in self.results})


def effective_hyperparameters(config: RunConfig) -> dict[str, JSONScalar]:
    """The hyperparameters `config`'s agent runs with, its defaults resolved (built, not trained)."""
    env, agent = prepare(config)
    env.close()
    return agent.hyperparameters()
