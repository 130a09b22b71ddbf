"""Agents × seeds comparisons, the study behind `crawler compare`: every (agent, seed) is one cell of the
engine (`cells`), summarised per agent with medians and intervals (`stats`); `reports` writes them out.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from crawler.envs import EnvConfig
from crawler.errors import CrawlerError
from crawler.runs import RunConfig, prepare
from crawler.studies.backends import Backend
from crawler.studies.cells import SeedResult, run_cells
from crawler.studies.stats import median_ci, wilson_interval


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
        budget = max(r.decisions for r in results)
        stable = [r.decisions_to_stable if r.decisions_to_stable is not None else r.decisions for r in results]
        forward = [r.decisions_to_forward if r.decisions_to_forward is not None else r.decisions for r in results]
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
    # Each agent's hyperparameters as they ran, defaults resolved (for the figure's title and the table's note).
    hyperparameters: dict[str, dict] = dataclasses.field(default_factory=dict)

    @property
    def above_yardstick(self) -> list[SeedResult]:
        """Runs whose final gait, over the yardstick's steady window, is faster than the yardstick: the
        oracle missed that gait, and `crawler optimal --candidate` can take it."""
        return [r for r in self.results if r.above_yardstick]

    @property
    def yardsticks(self) -> list[float]:
        return sorted({r.yardstick for r in self.results})


def validate_comparison(
    agents: list[str],
    seeds: list[int],
    decisions: int,
    hyperparameters: dict[str, dict],
    eval_interval: int,
    threshold: float,
    jobs: int,
    yardstick: float | None = None,
    env_config: EnvConfig | None = None,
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
        raise CrawlerError(f"the yardstick (optimal speed) must be a positive speed, got {yardstick!r}")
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
    for agent in agents:  # the one check of a run: names, values, the environment, table sizes
        config = RunConfig(
            agent=agent,
            decisions=decisions,
            eval_interval=eval_interval,
            hyperparameters=dict(hyperparameters.get(agent, {})),
            env_config=env_config or EnvConfig(),
        )
        env_config, _ = prepare(config)
        env_config.close()


def compare(
    agents: list[str],
    seeds: list[int],
    decisions: int,
    yardstick: float,
    env_config: EnvConfig | None = None,
    hyperparameters: dict[str, dict] | None = None,
    eval_interval: int = 100,
    threshold: float = 0.9,
    jobs: int = 1,
    on_result: Callable[[SeedResult], None] | None = None,
    backend: Backend | None = None,
) -> Comparison:
    """Train every agent with every seed and summarise; `jobs` > 1 runs seeds in parallel worker processes,
    `backend` (which then sets the jobs) on Ray.

    Each seed is deterministic, so the results do not depend on `jobs`. `on_result` is called in this process as
    each seed finishes (in completion order); the returned results are ordered by (agent, seed) as given.
    """
    env_config = EnvConfig() if env_config is None else env_config
    hyperparameters = hyperparameters or {}
    validate_comparison(
        agents, seeds, decisions, hyperparameters, eval_interval, threshold, jobs, yardstick, env_config
    )
    configs = [
        RunConfig(
            agent=agent,
            decisions=decisions,
            seed=seed,
            eval_interval=eval_interval,
            hyperparameters=dict(hyperparameters.get(agent, {})),
            env_config=dataclasses.replace(env_config),
        )
        for agent in agents
        for seed in seeds
    ]
    ordered = run_cells(configs, yardstick, threshold, jobs, on_result, backend)
    summaries = [AgentSummary.of(agent, [r for r in ordered if r.agent == agent], threshold) for agent in agents]
    effective = {agent: effective_hyperparameters(configs[agents.index(agent) * len(seeds)]) for agent in agents}
    return Comparison(
        results=ordered,
        summaries=summaries,
        yardstick=yardstick,
        threshold=threshold,
        env_config=env_config,
        hyperparameters=effective,
    )


def effective_hyperparameters(config: RunConfig) -> dict:
    """The hyperparameters `config`'s agent runs with, its defaults resolved (built, not trained)."""
    env, agent = prepare(config)
    env.close()
    return agent.hyperparameters()
