"""Does the yardstick hold? On each grid and robot variant, solve the oracle and train every agent on several
seeds, then compare each run's final greedy gait with the yardstick over the same steady window. Behind
`crawler bench --yardstick`, whose table docs/results.md#the-yardstick-on-other-grids-and-robots shows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from crawler.envs import EnvConfig
from crawler.envs.gaits import beats_yardstick
from crawler.errors import CrawlerError
from crawler.oracle import solve_oracle
from crawler.runs import RunConfig, prepare
from crawler.studies.cells import SeedResult, run_cells

# The grids and robots the yardstick must hold on, with the training budget of each: finer grids take
# longer to learn (rmax needs a median of 300 decisions at 9 × 13 and 1,500 at 13 × 19).
VARIANTS: dict[str, tuple[str, EnvConfig, int]] = {  # id: (label, env, training decisions)
    "5x7": ("5 × 7", EnvConfig(arm_buckets=5, hand_buckets=7), 3000),
    "default": ("9 × 13 (default)", EnvConfig(), 5000),
    "13x19": ("13 × 19", EnvConfig(arm_buckets=13, hand_buckets=19), 8000),
    "17x25": ("17 × 25", EnvConfig(arm_buckets=17, hand_buckets=25), 12000),
    "33x49": ("33 × 49", EnvConfig(arm_buckets=33, hand_buckets=49), 20000),
    "friction0.6": ("friction × 0.6", EnvConfig(friction_scale=0.6), 5000),
    "friction1.5": ("friction × 1.5", EnvConfig(friction_scale=1.5), 5000),
    "mass0.5": ("mass × 0.5", EnvConfig(mass_scale=0.5), 5000),
    "mass2": ("mass × 2", EnvConfig(mass_scale=2.0), 5000),
}
AGENTS = ("rmax", "explore", "qlearning")
EVALUATIONS_PER_RUN = 10  # only the final gait is compared; fewer evaluations leave more time to learn


@dataclass
class AgentOutcome:
    """One agent's runs on one variant: the fastest and the median final gait (steady window, m/decision),
    and how many ended above the yardstick; `refused` says why the agent could not run there."""

    agent: str
    runs: int = 0
    best_speed: float = float("nan")
    median_speed: float = float("nan")
    above_yardstick: int = 0
    refused: str = ""


@dataclass
class VariantRow:
    """One line of the table: the oracle's yardstick with its cost, and every agent's outcome."""

    variant: str
    env_config: EnvConfig
    decisions: int
    yardstick: float
    found_by: str
    oracle_seconds: float
    oracle_decisions: int
    agents: list[AgentOutcome]
    above: list[SeedResult]  # runs whose final gait beat the yardstick


def measure_variant(
    name: str,
    env_config: EnvConfig,
    decisions: int,
    seeds: Sequence[int],
    agents: Sequence[str] = AGENTS,
    jobs: int = 1,
    on_result: Callable[[SeedResult], None] | None = None,
) -> VariantRow:
    """Solve `env_config`'s oracle (from the cache if solved before) and train each agent with each seed."""
    oracle = solve_oracle(env_config)
    outcomes, configs = [], []
    for agent in agents:
        config = RunConfig(agent=agent, decisions=decisions, eval_interval=max(1, decisions // EVALUATIONS_PER_RUN))
        try:
            env, _ = prepare(dataclasses.replace(config, env_config=env_config))
            env.close()
        except CrawlerError as refusal:  # e.g. lspi's feature matrix of a 65 × 97 grid
            outcomes.append(AgentOutcome(agent, refused=str(refusal)))
            continue
        outcomes.append(AgentOutcome(agent))
        configs += [dataclasses.replace(config, seed=seed, env_config=env_config) for seed in seeds]
    results = run_cells(configs, oracle.yardstick, jobs=jobs, on_result=on_result)
    above = [r for r in results if r.above_yardstick]
    for outcome in outcomes:
        speeds = [r.final_gait_speed for r in results if r.agent == outcome.agent]
        if speeds:
            outcome.runs = len(speeds)
            outcome.best_speed, outcome.median_speed = float(np.max(speeds)), float(np.median(speeds))
            outcome.above_yardstick = sum(beats_yardstick(s, oracle.yardstick) for s in speeds)
    return VariantRow(
        variant=name,
        env_config=env_config,
        decisions=decisions,
        yardstick=oracle.yardstick,
        found_by=oracle.found_by,
        oracle_seconds=oracle.solve_seconds,
        oracle_decisions=int(oracle.search["walk_decisions"] + oracle.search["decisions_executed"]),
        agents=outcomes,
        above=above,
    )


def table_markdown(rows: Sequence[VariantRow]) -> list[str]:
    """The table as Markdown: speeds in mm per decision, each agent's best final gait with its fraction."""
    agents = [outcome.agent for outcome in rows[0].agents] if rows else []
    header = (
        "| robot, grid | yardstick | found by | oracle s | oracle decisions | budget | "
        + " | ".join(f"{agent} best (median)" for agent in agents)
        + " | runs above |"
    )
    lines = [header, "|" + "---|" * (7 + len(agents))]
    for row in rows:
        cells = []
        for outcome in row.agents:
            if outcome.refused:
                cells.append("refused: its dense model is too large" if "dense" in outcome.refused else "refused")
            else:
                cells.append(
                    f"{outcome.best_speed * 1000:.3f} ({outcome.median_speed * 1000:.3f}), "
                    f"{outcome.best_speed / row.yardstick:.0%}"
                )
        runs = sum(o.runs for o in row.agents)
        lines.append(
            f"| {row.variant} | {row.yardstick * 1000:.3f} | {row.found_by} | {row.oracle_seconds:.0f} | "
            f"{row.oracle_decisions:,} | {row.decisions:,} | " + " | ".join(cells) + f" | {len(row.above)} of {runs} |"
        )
    return lines
