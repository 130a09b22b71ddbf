"""`crawler demo`: the hand-written gait and its reverse, and their speeds."""

from __future__ import annotations

import argparse

from crawler.cli import flags
from crawler.envs.gaits import Gait, handwritten_gait, measure_gait, reverse_gait
from crawler.limits import check_decisions


def add_parser(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = commands.add_parser("demo", help="run the hand-written gait and its reverse", description=run.__doc__)
    parser.add_argument("--cycles", type=flags.count(1), default=5, help="gait cycles to measure (default 5)")
    flags.add_env_flags(parser)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the hand-written gait and its reverse, print their speeds."""
    env_config = flags.env_config(args)
    unit, scale = env_config.shown_unit
    env = env_config.make()
    try:
        start, actions = handwritten_gait(env)
        check_decisions("--cycles × the gait's moves", args.cycles * len(actions))
        forward = measure_gait(env, Gait(start, tuple(actions)), cycles=args.cycles).speed
        reverse_start, reverse_actions = reverse_gait(start, actions)
        backward = measure_gait(env, Gait(reverse_start, tuple(reverse_actions)), cycles=args.cycles).speed
    finally:
        env.close()
    print(f"hand-written gait: {len(actions)} moves per cycle from buckets {start}")
    print(f"  forward : {forward * scale:+.2f} {unit} per decision")
    print(f"  reversed: {backward * scale:+.2f} {unit} per decision")
    return 0
