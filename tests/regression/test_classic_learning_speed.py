"""Learning-speed regression on the classic CS188 robot (`crawler/CrawlerClassic-v0`), through the one training loop as
`crawler compare` runs it: a sweep of seeds 50-59 against the exact optimum."""

from __future__ import annotations

from pathlib import Path

import pytest

from crawler.envs import EnvConfig
from crawler.studies import Backend, ResultsTable, SweepSpec, run_sweep

CLASSIC = EnvConfig(robot="classic")


@pytest.mark.slow
def test_agents_learn_the_classic_gait_at_their_measured_speed(tmp_path: Path) -> None:
    # The one training loop on the classic robot, seeds 50-59, evaluations every 100 decisions, 90 % of the
    # exact optimum (3.466 px), 20,000-decision runs. Measured: rmax stable from 100-300 decisions, median
    # 200, on 10/10; qlearning (ε = 0.8) from 3,100-9,000, median 4,850, on 10/10 (explore: 0/10, its greedy
    # gait stays at 50.7 %). Thresholds leave 2x margin; rmax runs 2,000 decisions here, which its measured
    # worst case fits 6 times over.
    seeds = list(range(50, 60))
    summaries = {}
    for agent, budget in (("rmax", 2_000), ("qlearning", 20_000)):  # as `crawler compare` runs them: a sweep
        spec = SweepSpec({"agent": [agent]}, seeds, budget, env_config=CLASSIC)
        table = ResultsTable(tmp_path / agent / "results.csv")
        (summaries[agent],) = run_sweep(spec, table, Backend("local", 2), lambda _: 3.4659).comparison().summaries
    rmax, qlearning = summaries["rmax"], summaries["qlearning"]
    assert rmax.reached == 10 and rmax.stable_median <= 400, rmax
    assert qlearning.reached == 10 and qlearning.stable_median <= 10_000, qlearning
