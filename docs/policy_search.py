"""How much of the gap to the optimum policy search over gaits closes, and at what cost in decisions.

Each seed trains `search` through the one training loop: approximate Q-learning for its `learn_decisions`,
then hill climbing on the gait by executed reward. Every decision of the search is a decision of the run.
Per seed it prints, as fractions of the yardstick, each over the yardstick's steady window:

- start: the greedy gait after the learning phase, run from the middle state (as every evaluation is);
- best loop: the fastest loop of that greedy policy from any state (the search scores all of them first,
  so this is the stricter start);
- end: the final greedy gait;

then the gap closed from each start ((end - start) / (1 - start)), and the decisions the search spent until
its last improvement (the final gait) out of its budget. The medians are over the seeds whose start is below
90 % of the yardstick.

    .venv/bin/python docs/policy_search.py --first-seed 2000 --decisions 4000
    .venv/bin/python docs/policy_search.py --first-seed 2000 --decisions 10000 --arm-buckets 17 --hand-buckets 25
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from crawler.envs import EnvConfig
from crawler.envs.gaits import Gait, policy_gait, steady_speed
from crawler.oracle import yardstick as solve_yardstick
from crawler.runs import RunConfig, TrainingRun
from learners import Search

# Seeds whose start is at least this fraction of the yardstick have no gap worth closing.
BELOW = 0.9


def gap_closed(start: float, end: float) -> float:
    return (end - start) / (1.0 - start) if start < 1.0 else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=2000)
    parser.add_argument("--decisions", type=int, default=4000)
    parser.add_argument("--learn-decisions", type=int, default=1000)
    parser.add_argument("--arm-buckets", type=int, default=9)
    parser.add_argument("--hand-buckets", type=int, default=13)
    parser.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="another search hyperparameter (JSON value)"
    )
    args = parser.parse_args()
    settings = {"learn_decisions": args.learn_decisions}
    for setting in args.set:
        name, _, value = setting.partition("=")
        try:
            settings[name] = json.loads(value)
        except ValueError:  # a word, such as a feature set's name
            settings[name] = value
    env_config = EnvConfig(arm_buckets=args.arm_buckets, hand_buckets=args.hand_buckets)
    yardstick = solve_yardstick(env_config)
    print(
        f"{args.arm_buckets} x {args.hand_buckets} buckets, yardstick {yardstick * 1000:.3f} mm/decision; "
        f"{args.learn_decisions} decisions of approx, then {args.decisions - args.learn_decisions} of search"
        + "".join(f"; {setting}" for setting in args.set)
    )
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        config = RunConfig(
            agent="search",
            decisions=args.decisions,
            seed=seed,
            env_config=env_config,
            eval_interval=args.decisions,  # the figures below are measured here, not from the curve
            hyperparameters=settings,
        )
        run = TrainingRun.from_config(config, optimal_speed=yardstick)
        try:
            agent = run.agent
            assert isinstance(agent, Search)
            run.run(until=args.learn_decisions)
            start = steady_speed(run.eval_env, policy_gait(run.eval_env, run.greedy_policy())) / yardstick
            loops = [Gait(run.env.buckets(states[0]), actions) for states, actions in agent.greedy_loops()]
            best_loop = max((steady_speed(run.eval_env, loop) / yardstick for loop in loops), default=start)
            run.run()
            end = steady_speed(run.eval_env, policy_gait(run.eval_env, run.greedy_policy())) / yardstick
            spent = max(agent.improved_at - args.learn_decisions, 0)
        finally:
            run.close()
        rows.append((start, max(best_loop, start), end, spent))
        print(
            f"seed {seed}: start {start:6.1%}, best loop {max(best_loop, start):6.1%}, end {end:6.1%}; gap closed "
            f"{gap_closed(start, end):5.0%} (from the best loop {gap_closed(max(best_loop, start), end):5.0%}); "
            f"final gait after {spent:,} of {args.decisions - args.learn_decisions:,} search decisions"
        )
    table = np.array(rows)
    below = table[table[:, 0] < BELOW]
    if not len(below):
        print(f"no seed starts below {BELOW:.0%} of the yardstick")
        return
    closed = [gap_closed(start, end) for start, _, end, _ in below]
    strict = [gap_closed(loop, end) for _, loop, end, _ in below]
    print(
        f"{len(below)} of {len(table)} seeds start below {BELOW:.0%}; median start {np.median(below[:, 0]):.1%}, "
        f"best loop {np.median(below[:, 1]):.1%}, end {np.median(below[:, 2]):.1%}; median gap closed "
        f"{np.nanmedian(closed):.0%} (from the best loop {np.nanmedian(strict):.0%}); median "
        f"{np.median(below[:, 3]):,.0f} search decisions to the final gait; "
        f"{int((table[:, 2] > 1.0 + 1e-9).sum())} of {len(table)} ended above the yardstick"
    )


if __name__ == "__main__":
    main()
