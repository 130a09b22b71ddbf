"""`crawler optimal`: the discretised crawler's optimal gait (the yardstick), its executed speed, the γ table
and the Markov figures."""

from __future__ import annotations

import argparse
import json
from typing import Any

from crawler.cli import flags
from crawler.cli.console import phase_progress


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "optimal", help="the optimal gait (the yardstick), its real speed, γ table", description=run.__doc__
    )
    parser.add_argument(
        "--walk-decisions",
        type=flags.decision_count(1),
        default=6000,
        help="length of the exploratory walk that measures the model (default 6000)",
    )
    parser.add_argument("--seed", type=flags.count(0), default=0, help="seed of the walk (default 0)")
    parser.add_argument("--no-cache", action="store_true", help="solve again even if a cached result exists")
    parser.add_argument("--json", action="store_true", help="print the whole result as JSON")
    flags.add_env_flags(parser)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Compute the discretised crawler's optimal gait, check it in the simulator, and report how Markov it is."""
    from crawler import oracle

    with phase_progress("walking the model") as on_progress:
        result = oracle.solve_oracle(
            flags.env_config(args),
            walk_decisions=args.walk_decisions,
            seed=args.seed,
            use_cache=not args.no_cache,
            on_progress=on_progress,
        )
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
        return 0
    for line in report_lines(result):
        print(line)
    return 0


def report_lines(result: Any) -> list[str]:
    """The oracle's result as a person reads it (mm per decision)."""
    mm = 1000.0
    lines = [
        f"optimal speed (model, Karp's max-mean cycle): {result.optimal_model_speed * mm:.3f} mm per decision",
        f"  cross-check, relative value iteration gain : {result.rvi_gain * mm:.3f} mm per decision",
        f"optimal cycle, {len(result.cycle_actions)} moves from buckets {result.cycle_start}:",
        f"  {', '.join(result.cycle_moves)}",
        f"  executed in the simulator: {result.executed_speed * mm:.3f} mm per decision "
        f"({result.executed_speed / result.optimal_model_speed:.1%} of its model speed)",
        "runners-up (model -> executed, mm per decision):",
    ]
    for rank, runner in enumerate(result.runners_up, start=2):
        lines.append(
            f"  #{rank}: {runner['model_speed'] * mm:.3f} -> {runner['executed_speed'] * mm:.3f}, "
            f"{len(runner['actions'])} moves"
        )
    lines += [
        f"yardstick (best executed): {result.yardstick * mm:.3f} mm per decision",
        "gait chosen by γ-discounted optimisation (mm per decision):",
        "  γ       model    executed   of yardstick",
    ]
    for gamma, row in result.discounted.items():
        lines.append(
            f"  {gamma:<6}  {row['model_speed'] * mm:6.3f}   {row['executed_speed'] * mm:6.3f}     "
            f"{row['fraction_of_yardstick']:6.1%}"
        )
    markov = result.markov
    origin = "read from cache" if result.from_cache else f"solved in {result.solve_seconds:.1f} s and cached"
    lines += [
        "Markov check over the model walk:",
        f"  reward spread of a (state, action): median {markov['spread_median_mm']:.3f} mm "
        f"({markov['spread_median_fraction']:.1%} of the yardstick), 90th percentile "
        f"{markov['spread_p90_mm']:.3f} mm ({markov['spread_p90_fraction']:.1%}); "
        f"on the optimal cycle's pairs: median {markov['cycle_spread_median_mm']:.3f} mm",
        f"  next-state purity: min {markov['purity_min']:.3f}, mean {markov['purity_mean']:.3f} "
        f"({markov['legal_pairs']} legal pairs, each visited ≥ {markov['visits_min']} times)",
        f"({origin}; walk of {result.walk_decisions} decisions, seed {result.seed})",
    ]
    return lines
