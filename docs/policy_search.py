"""How much of the gap to the optimum hill-climbing policy search closes, and at what cost in decisions.

Each seed trains `search` (approximate Q-learning for its `learn_decisions`, then hill climbing on the weights
by executed reward) through the one training loop. The start is the greedy gait at the end of the learning
phase; the end is the final greedy gait over the yardstick's steady window. Every decision of the search
is a decision of the run, so the cost is the budget after the learning phase.

    .venv/bin/python docs/policy_search.py --seeds 10 --first-seed 200 --decisions 4000
"""

from __future__ import annotations

import argparse

import numpy as np

from crawler.envs import EnvConfig
from crawler.oracle import yardstick as solve_yardstick
from crawler.runs import RunConfig
from crawler.studies import run_cells


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=200)
    parser.add_argument("--decisions", type=int, default=4000)
    parser.add_argument("--learn-decisions", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    env_config = EnvConfig()
    yardstick = solve_yardstick(env_config)
    configs = [
        RunConfig(
            agent="search",
            decisions=args.decisions,
            seed=seed,
            env_config=env_config,
            hyperparameters={"learn_decisions": args.learn_decisions},
        )
        for seed in range(args.first_seed, args.first_seed + args.seeds)
    ]
    starts, ends = [], []
    print(f"yardstick {yardstick * 1000:.3f} mm/decision; search after {args.learn_decisions} decisions of approx")
    for result in run_cells(configs, yardstick, jobs=args.jobs):
        at_start = result.curve_speeds[np.searchsorted(result.curve_decisions, args.learn_decisions)]
        starts.append(at_start / yardstick)
        ends.append(result.final_gait_speed / yardstick)
        print(f"seed {result.seed}: {starts[-1]:6.1%} at the start of the search -> {ends[-1]:6.1%} at the end")
    starts_array, ends_array = np.array(starts), np.array(ends)
    gap = 1.0 - starts_array
    closed = np.where(gap > 1e-9, (ends_array - starts_array) / np.where(gap > 1e-9, gap, 1.0), np.nan)
    print(
        f"median start {np.median(starts_array):.1%}, median end {np.median(ends_array):.1%}, "
        f"median gap closed {np.nanmedian(closed):.0%} (of seeds below the optimum), "
        f"{args.decisions - args.learn_decisions} decisions of search per seed; "
        f"{int((ends_array > 1.0 + 1e-9).sum())} of {len(ends)} ended above the yardstick"
    )


if __name__ == "__main__":
    main()
