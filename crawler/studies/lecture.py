"""The lecture's demo (CS188): ε = 0.8 Q-learning against the exploration-function agent, with rmax for
reference, on either robot. It measures what the lecture shows: the online speed while learning (the mean
reward over a trailing window, what a student watching the crawler sees) and the greedy speed (what the
learnt policy would do), as fractions of the optimum, over many seeds.

Every run is a cell of the study engine (`cells`), so it is the one training loop with its evaluations.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crawler.atomic import write_text_atomically
from crawler.envs import EnvConfig
from crawler.errors import CrawlerError
from crawler.runs import RunConfig, decisions_to_stable
from crawler.studies.cells import SeedResult, run_cells
from crawler.studies.reports import log_decision_axis, save_figure, series_style
from crawler.studies.stats import median_ci, wilson_interval

ONLINE_TARGET = 0.5  # the online speed "crawls" from half the optimum
GREEDY_TARGET = 0.9  # the greedy policy crawls once it stays at 90 % of the optimum


@dataclass(frozen=True)
class LecturePlan:
    """What the demo runs on one robot.

    Attributes:
        budgets: decisions per run, per agent.
        eval_interval: decisions between greedy evaluations (and points of the online curve).
        window: the online speed is the mean reward over this many trailing decisions (a multiple of
            `eval_interval`).
    """

    budgets: dict[str, int]
    eval_interval: int
    window: int

    def check(self) -> None:
        if self.window < self.eval_interval or self.window % self.eval_interval:
            raise CrawlerError(
                f"the online window ({self.window}) must be a multiple of the evaluation interval "
                f"({self.eval_interval})"
            )
        short = [agent for agent, budget in self.budgets.items() if budget < self.window]
        if short:
            raise CrawlerError(f"the budget of {', '.join(short)} is below the online window ({self.window})")


# Budgets that fit 20 seeds in about half an hour on two cores: the classic robot trains about 12,000
# decisions a second (qlearning), 7,500 (explore) and 4,000 (rmax, which plans); the physics one about 400.
# The lecture's claim is about ε = 0.8 over a million steps, so qlearning gets them; explore and rmax settle
# within a few thousand decisions (measured on seeds 1000-1001), so their reference runs are shorter.
PLANS = {
    "classic": LecturePlan({"qlearning": 1_000_000, "explore": 200_000, "rmax": 100_000}, 500, 1000),
    "physics": LecturePlan({"qlearning": 5000, "explore": 5000, "rmax": 5000}, 50, 250),
}


def online_curve(result: SeedResult, window: int) -> tuple[np.ndarray, np.ndarray]:
    """(decisions, online speed): the mean reward over the `window` decisions before each evaluation that
    has that many behind it, from the cumulative reward at the evaluations."""
    decisions = np.concatenate([[0], result.curve_decisions])
    rewards = np.concatenate([[0.0], result.curve_reward])
    ends = np.flatnonzero(decisions >= window)
    starts = np.searchsorted(decisions, decisions[ends] - window)
    exact = decisions[starts] == decisions[ends] - window
    ends, starts = ends[exact], starts[exact]
    return decisions[ends], (rewards[ends] - rewards[starts]) / (decisions[ends] - decisions[starts])


def first_at_or_above(decisions: np.ndarray, values: np.ndarray, target: float) -> int | None:
    """The first decision whose value is ≥ `target`, or None."""
    above = np.flatnonzero(values >= target)
    return int(decisions[above[0]]) if len(above) else None


@dataclass
class Milestone:
    """When a milestone was reached over the seeds: how many reached it, and the median decision with its 95 %
    bootstrap interval, a seed that never reached it counting as its budget (so the median is a lower bound
    once any seed is capped, and `capped` says so)."""

    reached: int
    seeds: int
    reached_ci: tuple[float, float]
    median: float
    ci: tuple[float, float]
    capped: bool

    @classmethod
    def of(cls, values: list[int | None], budget: int) -> Milestone:
        filled = [budget if v is None else v for v in values]
        median, low, high = median_ci(filled)
        reached = sum(v is not None for v in values)
        return cls(reached, len(values), wilson_interval(reached, len(values)), median, (low, high), median >= budget)

    def text(self) -> str:
        if self.reached == 0:
            return "never"
        prefix = "≥ " if self.capped else ""
        return f"{prefix}{self.median:,.0f} [{self.ci[0]:,.0f}, {self.ci[1]:,.0f}]"


@dataclass
class LectureRow:
    """One agent of the demo over its seeds."""

    agent: str
    budget: int
    online: Milestone  # first decision whose trailing-window online speed is ≥ ONLINE_TARGET of the optimum
    greedy: Milestone  # first decision from which the greedy speed stays ≥ GREEDY_TARGET of the optimum
    regret_median: float
    regret_ci: tuple[float, float]
    final_online: float  # median fraction of the optimum over the last window
    final_greedy: float  # median fraction of the optimum at the last evaluation


def seed_milestones(result: SeedResult, yardstick: float, window: int) -> tuple[int | None, int | None]:
    """(first online ≥ ONLINE_TARGET, stable greedy ≥ GREEDY_TARGET) of one run, in decisions."""
    decisions, online = online_curve(result, window)
    first_online = first_at_or_above(decisions, online / yardstick, ONLINE_TARGET)
    stable = decisions_to_stable(result.curve_decisions, result.curve_speeds, GREEDY_TARGET * yardstick)
    return first_online, stable


def lecture_rows(results: list[SeedResult], yardstick: float, plan: LecturePlan) -> list[LectureRow]:
    rows = []
    for agent in dict.fromkeys(r.agent for r in results):
        mine = [r for r in results if r.agent == agent]
        milestones = [seed_milestones(r, yardstick, plan.window) for r in mine]
        budget = max(r.decisions for r in mine)
        regret, low, high = median_ci([r.cumulative_regret for r in mine])
        rows.append(
            LectureRow(
                agent=agent,
                budget=budget,
                online=Milestone.of([m[0] for m in milestones], budget),
                greedy=Milestone.of([m[1] for m in milestones], budget),
                regret_median=regret,
                regret_ci=(low, high),
                final_online=float(np.median([online_curve(r, plan.window)[1][-1] / yardstick for r in mine])),
                final_greedy=float(np.median([r.final_fraction for r in mine])),
            )
        )
    return rows


def run_lecture(
    env_config: EnvConfig,
    seeds: list[int],
    plan: LecturePlan,
    yardstick: float,
    jobs: int = 1,
    on_result: Callable[[SeedResult], None] | None = None,
) -> list[SeedResult]:
    """Every lecture agent with every seed on `env_config`, in (agent, seed) order."""
    plan.check()
    if not seeds:
        raise CrawlerError("give at least one seed")
    if not (math.isfinite(yardstick) and yardstick > 0):
        raise CrawlerError(f"the yardstick must be a positive speed, got {yardstick!r}")
    configs = [
        RunConfig(
            agent=agent,
            decisions=budget,
            seed=seed,
            eval_interval=plan.eval_interval,
            env_config=dataclasses.replace(env_config),
        )
        for agent, budget in plan.budgets.items()
        for seed in seeds
    ]
    for config in configs:
        config.check()
    return run_cells(configs, yardstick, GREEDY_TARGET, jobs, on_result)


def lecture_markdown(
    rows: list[LectureRow], env_config: EnvConfig, plan: LecturePlan, yardstick: float, seeds: int
) -> str:
    """The table, and what it says of the lecture's two claims, from the numbers."""
    unit, scale = env_config.shown_unit
    online, greedy = f"{ONLINE_TARGET:.0%}", f"{GREEDY_TARGET:.0%}"
    lines = [
        f"Robot: {env_config.robot}; optimum {yardstick * scale:.3f} {unit}/decision; {seeds} seeds; online speed = "
        f"mean reward over the last {plan.window:,} decisions; medians with 95 % bootstrap intervals; a seed that "
        "never reaches a milestone counts as its budget (≥: a lower bound).",
        "",
        f"| agent | budget | online ≥ {online} (seeds) | decisions to online ≥ {online} | stable greedy ≥ {greedy} "
        f"(seeds) | decisions to stable greedy ≥ {greedy} | regret ({env_config.unit}) | final online | final greedy |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row.agent} | {row.budget:,} | {row.online.reached}/{row.online.seeds} | {row.online.text()} | "
            f"{row.greedy.reached}/{row.greedy.seeds} | {row.greedy.text()} | "
            f"{row.regret_median:,.1f} [{row.regret_ci[0]:,.1f}, {row.regret_ci[1]:,.1f}] | "
            f"{row.final_online:.0%} | {row.final_greedy:.0%} |"
        )
    lines += ["", *verdict_lines(rows, plan.window)]
    return "\n".join(lines) + "\n"


def verdict_lines(rows: list[LectureRow], window: int) -> list[str]:
    """The lecture's claims, each checked against the measured rows."""
    by_agent = {row.agent: row for row in rows}
    lines = []
    q, explore, rmax = by_agent.get("qlearning"), by_agent.get("explore"), by_agent.get("rmax")
    if q is not None:
        if not q.greedy.capped:
            verdict = "holds" if q.greedy.median >= 1_000_000 else "does not hold"
        else:  # half the seeds or more never got there within the budget
            verdict = "holds" if q.budget >= 1_000_000 else f"is not decided within {q.budget:,} decisions"
        lines.append(
            f"- Claim 1, ε = 0.8 explores for over a million steps before its greedy policy crawls: "
            f"{verdict} here. Its greedy policy is stable at "
            f"≥ {GREEDY_TARGET:.0%} on {q.greedy.reached}/{q.greedy.seeds} seeds, from {q.greedy.text()} decisions."
            f" Its online speed reaches {ONLINE_TARGET:.0%} on {q.online.reached}/{q.online.seeds} seeds and ends "
            f"at {q.final_online:.0%}: while ε = 0.8 explores, the crawler watched does not crawl."
        )
    if explore is not None:
        quick = explore.online.reached == explore.online.seeds and (
            q is None or q.online.reached == 0 or explore.online.median < q.online.median
        )
        lines.append(
            f"- Claim 2, the exploration-function agent starts crawling right away: "
            f"{'holds' if quick else 'does not hold'} here. Its online speed reaches {ONLINE_TARGET:.0%} on "
            f"{explore.online.reached}/{explore.online.seeds} seeds, from {explore.online.text()} decisions, and "
            f"ends at {explore.final_online:.0%}; its greedy policy is stable at ≥ {GREEDY_TARGET:.0%} on "
            f"{explore.greedy.reached}/{explore.greedy.seeds} seeds."
            + (
                f" For reference, rmax's online speed reaches {ONLINE_TARGET:.0%} from {rmax.online.text()} "
                f"decisions (no online speed is measured before the first window of {window:,})."
                if rmax is not None
                else ""
            )
        )
    return lines


def write_seed_csv(results: list[SeedResult], yardstick: float, plan: LecturePlan, path: Path) -> None:
    """One line per run: its milestones, regret and final fractions."""
    lines = ["agent,seed,budget,online_50,stable_greedy_90,cumulative_regret,final_online_fraction,final_fraction"]
    for r in results:
        first_online, stable = seed_milestones(r, yardstick, plan.window)
        final_online = online_curve(r, plan.window)[1][-1] / yardstick
        lines.append(
            ",".join(
                str(v)
                for v in (
                    r.agent,
                    r.seed,
                    r.decisions,
                    "" if first_online is None else first_online,
                    "" if stable is None else stable,
                    repr(r.cumulative_regret),
                    repr(float(final_online)),
                    repr(r.final_fraction),
                )
            )
        )
    write_text_atomically(path, "\n".join(lines) + "\n")


def plot_lecture(results: list[SeedResult], yardstick: float, plan: LecturePlan, title: str, path: Path) -> None:
    """PNG: online speed (left) and greedy speed (right) as fractions of the optimum, median and 95 % band of
    the median over seeds, on a log decision axis."""
    # Lazy: matplotlib (0.3 s) loads only when a figure is drawn
    from matplotlib.figure import Figure

    figure = Figure(figsize=(13, 4.5), layout="constrained")
    online_axis, greedy_axis = figure.subplots(1, 2)
    for index, agent in enumerate(dict.fromkeys(r.agent for r in results)):
        mine = [r for r in results if r.agent == agent]
        colour, style = series_style(index)
        curves = [online_curve(r, plan.window) for r in mine]
        length = min(len(c[0]) for c in curves)
        online = np.array([c[1][:length] / yardstick for c in curves])
        length_greedy = min(len(r.curve_decisions) for r in mine)
        greedy = np.array([r.curve_speeds[:length_greedy] / yardstick for r in mine])
        for axis, x, data in (
            (online_axis, curves[0][0][:length], online),
            (greedy_axis, mine[0].curve_decisions[:length_greedy], greedy),
        ):
            median, low, high = median_ci(data)
            axis.plot(x, median, color=colour, linestyle=style, label=f"{agent} (n={len(mine)})")
            axis.fill_between(x, low, high, color=colour, alpha=0.2, linewidth=0)
    for axis, target, name in (
        (online_axis, ONLINE_TARGET, f"online speed (mean of the last {plan.window:,} rewards)"),
        (greedy_axis, GREEDY_TARGET, "greedy speed"),
    ):
        line = "--" if axis is online_axis else ":"
        label = f"{target:.0%} of the optimum ({'online' if axis is online_axis else 'greedy'})"
        axis.axhline(target, color="grey", linestyle=line, linewidth=1, label=label)
        axis.set(xlabel="decisions", ylabel="fraction of the optimum", title=name)
        log_decision_axis(axis)
        axis.grid(alpha=0.3)
    # One legend beside both panels, off the data: the agents once, then each panel's target.
    entries = dict(zip(*reversed(online_axis.get_legend_handles_labels()), strict=True))
    entries.update(zip(*reversed(greedy_axis.get_legend_handles_labels()), strict=True))
    figure.legend(list(entries.values()), list(entries), loc="outside right upper", fontsize="small")
    figure.suptitle(f"{title}: median over seeds, band = 95 % bootstrap CI of the median", fontsize="small")
    save_figure(figure, Path(path))
