"""The `crawler` command line: one subcommand per job; user errors become one line on stderr and exit code 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from crawler.errors import CrawlerError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (what is wrong and where to look) instead of usage + error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        sys.exit(EXIT_USAGE)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _add_env_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("environment")
    group.add_argument("--arm-buckets", type=int, default=9, help="number of arm angle buckets (default 9)")
    group.add_argument("--hand-buckets", type=int, default=13, help="number of hand angle buckets (default 13)")
    group.add_argument("--xml", default=None, help="MJCF model file (default: the packaged crawler)")


def _env_kwargs(args: argparse.Namespace) -> dict[str, object]:
    return {"xml_file": args.xml, "arm_buckets": args.arm_buckets, "hand_buckets": args.hand_buckets}


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the hand-written gait and its reverse, print their speeds."""
    from crawler.env import CrawlerEnv
    from crawler.gaits import gait_speed, handwritten_gait, reverse_gait

    env = CrawlerEnv(**_env_kwargs(args))  # type: ignore[arg-type]
    start, actions = handwritten_gait(env)
    forward = gait_speed(env, start, actions, cycles=args.cycles)
    backward = gait_speed(env, *reverse_gait(start, actions), cycles=args.cycles)
    print(f"hand-written gait: {len(actions)} moves per cycle from buckets {start}")
    print(f"  forward : {forward * 1000:+.2f} mm per decision")
    print(f"  reversed: {backward * 1000:+.2f} mm per decision")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Decisions per second of env.step and of the bare mj_step loop doing the same physics work."""
    from crawler.bench import measure_throughput

    result = measure_throughput(args.decisions, seed=args.seed, rounds=args.rounds, **_env_kwargs(args))
    steps = result.physics_steps / result.decisions
    print(f"{result.decisions} decisions, {steps:.1f} physics steps per decision (best of {args.rounds} rounds)")
    print(f"  env.step         : {result.env_decisions_per_second:8.0f} decisions/s")
    print(f"  bare mj_step loop: {result.raw_decisions_per_second:8.0f} decisions/s")
    print(f"  ratio            : {result.ratio:8.3f}  (target ≥ 0.85)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="crawler", description="A MuJoCo crawler robot that learns to crawl.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True

    demo = commands.add_parser("demo", help="run the hand-written gait and its reverse", description=cmd_demo.__doc__)
    demo.add_argument("--cycles", type=_positive_int, default=5, help="gait cycles to measure (default 5)")
    _add_env_arguments(demo)
    demo.set_defaults(handler=cmd_demo)

    bench = commands.add_parser(
        "bench", help="throughput of env.step vs the bare physics loop", description=cmd_bench.__doc__
    )
    bench.add_argument("--decisions", type=_positive_int, default=2000, help="decisions per round (default 2000)")
    bench.add_argument("--rounds", type=_positive_int, default=3, help="timed rounds, best kept (default 3)")
    bench.add_argument("--seed", type=int, default=0, help="seed of the random actions (default 0)")
    _add_env_arguments(bench)
    bench.set_defaults(handler=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.handler
    try:
        return handler(args)
    except CrawlerError as exc:
        sys.stderr.write(f"crawler {args.command}: error: {exc}\n")
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
