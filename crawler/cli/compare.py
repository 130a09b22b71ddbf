"""`crawler compare`: agents × seeds with confidence intervals; writes results.csv, curves.png, summary.md."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import learners
from crawler.cli import flags
from crawler.cli.console import phase_progress
from crawler.errors import CrawlerError


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "compare",
        help="agents x seeds with confidence intervals, CSV and PNG",
        description=run.__doc__,
        epilog="hyperparameters for --set AGENT.NAME=VALUE: " + flags.hyperparameter_summary(),
    )
    tabular = ",".join(
        name for name in reversed(list(learners.AGENTS)) if not issubclass(learners.AGENTS[name], learners.FeatureAgent)
    )
    parser.add_argument(
        "--agents",
        type=flags.text,
        default=tabular,
        help=f"comma-separated agents, from {', '.join(learners.AGENTS)} (default {tabular}, the tabular ones)",
    )
    flags.add_study_flags(parser, 0, "results.csv, curves.png, summary.md", "logs/compare-<time>/")
    parser.add_argument(
        "--decisions", type=flags.decision_count(1), default=10000, help="decisions per run: the budget (default 10000)"
    )
    parser.add_argument(
        "--eval-interval",
        type=flags.count(1),
        default=100,
        help="evaluate the greedy policy every N decisions (default 100)",
    )
    parser.add_argument(
        "--threshold", type=float, default=0.9, help="fraction of the optimal speed that counts as learnt (default 0.9)"
    )
    parser.add_argument(
        "--set",
        action="append",
        metavar="AGENT.NAME=VALUE",
        help="an agent hyperparameter, e.g. --set qlearning.epsilon=0.5 (repeatable)",
    )
    parser.add_argument("--log-x", action="store_true", help="decisions on a log axis in curves.png")
    flags.add_env_flags(parser)
    parser.set_defaults(handler=run)


def agent_settings(items: list[str], agents: list[str]) -> dict[str, dict[str, object]]:
    """Parse repeated `--set AGENT.NAME=VALUE` into {agent: {name: value}} (numbers where they parse)."""
    settings: dict[str, dict[str, object]] = {agent: {} for agent in agents}
    for item in items:
        target, equals, text = item.partition("=")
        agent, dot, name = target.partition(".")
        if not (equals and dot and name):
            raise CrawlerError(f"--set takes AGENT.NAME=VALUE (e.g. qlearning.epsilon=0.5), got {item!r}")
        if agent not in settings:
            raise CrawlerError(f"--set names agent {agent!r}, which is not among --agents {','.join(agents)}")
        value: object = text
        for kind in (int, float):
            try:
                value = kind(text)
                break
            except ValueError:
                continue
        settings[agent][name] = value
    return settings


def run(args: argparse.Namespace) -> int:
    """Compare agents over many seeds: decisions to a stable gait near the optimum, success rate, regret."""
    from rich.console import Console

    from crawler.oracle import solve_oracle
    from crawler.runs import RunFolder
    from crawler.studies import compare, validate_comparison
    from crawler.studies.reports import (
        above_yardstick_line,
        few_seeds_warning,
        plot_curves,
        summary_markdown,
        summary_table,
        write_above_yardstick,
        write_csv,
    )

    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    settings = agent_settings(args.set or [], agents)
    env = flags.env_config(args)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    flags.check_jobs(args.jobs)
    validate_comparison(agents, seeds, args.decisions, settings, args.eval_interval, args.threshold, args.jobs, env=env)
    output = Path(args.output_dir) if args.output_dir else Path("logs") / f"compare-{time.strftime('%Y%m%d-%H%M%S')}"
    RunFolder.create(output, hint="pick another --output-dir")
    with phase_progress("solving the optimal gait (the yardstick)") as on_progress:
        oracle = solve_oracle(env, on_progress=on_progress)
    console = Console(stderr=True)
    unit, scale = env.shown_unit
    console.print(f"yardstick (optimal gait, executed): {oracle.yardstick * scale:.3f} {unit} per decision")
    total = len(agents) * args.seeds
    done = 0

    def on_result(result: Any) -> None:
        nonlocal done
        done += 1
        stable = result.decisions_to_stable if result.decisions_to_stable is not None else "never"
        console.print(
            f"[{done}/{total}] {result.agent} seed {result.seed}: stable at {args.threshold:.0%} from {stable}, "
            f"final {result.final_fraction:.0%} of optimal"
        )

    comparison = compare(
        agents,
        seeds,
        args.decisions,
        oracle.yardstick,
        env=env,
        hyperparameters=settings,
        eval_interval=args.eval_interval,
        threshold=args.threshold,
        jobs=args.jobs,
        on_result=on_result,
    )
    write_csv(comparison, output / "results.csv")
    plot_curves(comparison, output / "curves.png", log_x=args.log_x)
    (output / "summary.md").write_text(summary_markdown(comparison))
    Console().print(summary_table(comparison))
    warning = few_seeds_warning(comparison)
    if warning:
        console.print(f"warning: {warning}")
    print(f"per-seed results: {output / 'results.csv'}")
    print(f"learning curves : {output / 'curves.png'}")
    print(f"summary table   : {output / 'summary.md'}")
    if write_above_yardstick(comparison, output / "above_yardstick.json"):
        print(above_yardstick_line(comparison).replace("**", ""))
        print(f"their gaits     : {output / 'above_yardstick.json'}")
    return 0
