"""The tuning protocol behind `crawler sweep --tune`: sweep the grid on tuning seeds, keep each agent's best
configuration, then run only those on fresh seeds, with an equal tuning budget for every agent.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from crawler.errors import CrawlerError
from crawler.studies.backends import Backend
from crawler.studies.cells import SeedResult
from crawler.studies.compare import AgentSummary
from crawler.studies.sweep import (
    ENV_AXES,
    Configuration,
    SweepResult,
    SweepSpec,
    YardstickOf,
    check_configurations,
    configurations,
    run_sweep,
)
from crawler.studies.table import ResultsTable


@dataclass
class TuneResult:
    """The tuning sweep (tuning seeds), each agent's chosen configuration, and those rerun on fresh seeds."""

    tuning: SweepResult
    chosen: dict[str, Configuration]
    fresh: SweepResult
    budget: dict[str, int]  # decisions spent tuning each agent: configurations × tuning seeds × decisions


def tuning_score(summary: AgentSummary) -> tuple[float, float]:
    """Lower is better: median decisions to a stable gait (the budget when never), then median regret."""
    return (summary.stable_median, summary.regret_median)


def check_equal_budget(found: Sequence[Configuration], spec: SweepSpec) -> dict[str, int]:
    """Each agent's number of configurations, which --tune needs equal, on one robot; else a `CrawlerError`."""
    robots = [name for name, values in spec.axes.items() if name in ENV_AXES and len(values) > 1]
    if robots:
        raise CrawlerError(
            f"--tune compares agents on one robot, but the grid varies {', '.join(robots)}: tune once per robot "
            "(each with its --output-dir), or sweep the robots without --tune"
        )
    counts: dict[str, int] = {}
    for configuration in found:
        counts[configuration.agent] = counts.get(configuration.agent, 0) + 1
    if len(set(counts.values())) > 1:
        shown = ", ".join(f"{agent} {n}" for agent, n in counts.items())
        raise CrawlerError(
            f"--tune needs the same number of configurations per agent, so each gets the same tuning budget; "
            f"the grid gives {shown}: add or drop values (an AGENT.NAME axis applies to one agent only)"
        )
    return counts


def tune(
    spec: SweepSpec,
    tuning_seeds: list[int],
    table: ResultsTable,
    backend: Backend,
    yardstick_of: YardstickOf,
    on_result: Callable[[SeedResult], None] | None = None,
    on_stage: Callable[[str], None] | None = None,
    on_retry: Callable[[int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> TuneResult:
    """Sweep the grid on `tuning_seeds`, choose each agent's best configuration (`tuning_score`), then run the
    chosen ones on `spec.seeds`, which must not overlap the tuning seeds. `on_stage(name)` announces each
    stage; the other callbacks are `run_sweep`'s."""
    overlap = sorted(set(tuning_seeds) & set(spec.seeds))
    if overlap:
        raise CrawlerError(f"the fresh seeds must not include tuning seeds (both have {overlap[:5]})")
    tuning_spec = dataclasses.replace(spec, seeds=list(tuning_seeds))
    found = configurations(tuning_spec)
    counts = check_equal_budget(found, spec)
    check_configurations(found, spec)
    if on_stage:
        on_stage("tuning")
    tuning = run_sweep(tuning_spec, table, backend, yardstick_of, found, on_result, on_retry, on_start)
    summaries = {s.label: s for s in tuning.comparison().summaries}
    chosen: dict[str, Configuration] = {}
    for configuration in found:  # the first of equal scores wins: the grid's order decides ties
        best = chosen.get(configuration.agent)
        if best is None or tuning_score(summaries[configuration.label]) < tuning_score(summaries[best.label]):
            chosen[configuration.agent] = configuration
    if on_stage:
        on_stage("fresh seeds")
    fresh = run_sweep(spec, table, backend, yardstick_of, list(chosen.values()), on_result, on_retry, on_start)
    budget = {agent: n * len(tuning_seeds) * spec.decisions for agent, n in counts.items()}
    return TuneResult(tuning, chosen, fresh, budget)
