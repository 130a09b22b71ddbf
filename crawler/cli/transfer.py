"""`crawler transfer`: learned gaits on friction × mass variants of their robot, each against that variant's
optimum; writes transfer.csv, transfer.md and transfer.png."""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from crawler.atomic import write_text_atomically
from crawler.cli import flags, study
from crawler.envs import EnvConfig
from crawler.studies.transfer import DEFAULT_FRICTIONS, DEFAULT_MASSES


def scale_list(text: str) -> tuple[float, ...]:
    """An argparse type: comma-separated positive numbers, e.g. "0.5,1,1.5"."""
    parts = [part.strip() for part in text.split(",")]
    try:
        values = tuple(float(part) for part in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated positive numbers, got {text!r}") from None
    bad = [part for part, value in zip(parts, values, strict=True) if not math.isfinite(value) or value <= 0]
    if bad:
        raise argparse.ArgumentTypeError(f"scales must be positive numbers, got {', '.join(bad)} in {text!r}")
    return values


scale_list.__name__ = "scales"  # argparse names the type in its messages


def _shown(scales: tuple[float, ...]) -> str:
    return ",".join(f"{scale:g}" for scale in scales)


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "transfer",
        help="learned gaits on friction x mass variants, against each one's optimum",
        description=run.__doc__,
    )
    parser.add_argument(
        "run_dirs",
        metavar="RUN_DIR",
        nargs="+",
        type=flags.text,
        help="run folders written by crawler train, side by side in the tables (e.g. one trained on the nominal "
        "robot, one with --randomise-friction / --randomise-mass)",
    )
    for name, default, what in (
        ("--friction", DEFAULT_FRICTIONS, "friction scales (rows)"),
        ("--mass", DEFAULT_MASSES, "mass scales, masses and inertias (columns)"),
    ):
        parser.add_argument(
            name,
            type=scale_list,
            default=default,
            metavar="S1,S2,…",
            help=f"{what}, comma-separated; each replaces the run's own scale, 1 = the model file's values "
            f"(default {_shown(default)})",
        )
    parser.add_argument(
        "--output-dir",
        type=flags.text,
        default=None,
        help="folder for transfer.csv, transfer.md, transfer.png (default logs/transfer-<time>/)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run each run's learned greedy gait on a grid of friction × mass variants of its robot and measure it
    against each variant's own optimum (the oracle's yardstick, solved once per variant and cached)."""
    from rich.console import Console

    from crawler.runs import RunFolder
    from crawler.studies.transfer import check_grid, transfer_table
    from crawler.studies.transfer_reports import (
        above_yardstick_lines,
        transfer_figure,
        transfer_markdown,
        transfer_rich_table,
        write_above_yardstick,
        write_csv,
    )

    walkers = [_learned_gait(Path(path), args.run_dirs) for path in args.run_dirs]
    for walker in walkers:  # every error a user can make, before a folder is made or an oracle solved
        check_grid(walker.env, args.friction, args.mass)
    output = Path(args.output_dir) if args.output_dir else Path("logs") / f"transfer-{time.strftime('%Y%m%d-%H%M%S')}"
    RunFolder.create(output, hint="pick another --output-dir")

    tables = []
    for walker in walkers:
        tables.append(
            transfer_table(
                walker.label,
                walker.env,
                walker.policy,
                args.friction,
                args.mass,
                description=walker.description,
                yardstick_of=study.yardstick_solver(None, EnvConfig(), announce=False),
                on_cell=partial(_print_cell, walker),
            )
        )
    write_csv(tables, output / "transfer.csv")
    write_text_atomically(output / "transfer.md", transfer_markdown(tables))
    transfer_figure(tables).savefig(output / "transfer.png", dpi=110)
    Console().print(transfer_rich_table(tables))
    for line in above_yardstick_lines(tables):  # one line each, never wrapped, so a log shows it whole
        print(f"warning: {line.replace('`', '')}", file=sys.stderr)
    print(f"per-variant results: {output / 'transfer.csv'}")
    print(f"table              : {output / 'transfer.md'}")
    print(f"heatmap            : {output / 'transfer.png'}")
    if write_above_yardstick(tables, output / "above_yardstick.json"):
        print(f"gaits above a yardstick: {output / 'above_yardstick.json'}")
    return 0


@dataclass(frozen=True)
class LearnedGait:
    """A run folder's final greedy policy and its robot, with a label and a description for the tables."""

    label: str
    description: str
    env: EnvConfig
    policy: np.ndarray


def _print_cell(walker: LearnedGait, cell: Any, done: int, total: int) -> None:
    from crawler.studies.transfer_reports import percent_text

    unit, scale = walker.env.shown_unit
    print(
        f"{walker.label} [{done}/{total}] friction × {cell.friction_scale:g}, mass × {cell.mass_scale:g}: "
        f"{percent_text(cell)} of {scale * cell.yardstick:.2f} {unit} per decision",
        file=sys.stderr,
        flush=True,
    )


def _learned_gait(path: Path, given: list[str]) -> LearnedGait:
    """The run in `path` as the tables show it (labelled by its folder's name, its path if names repeat)."""
    from crawler.runs import load_run

    run = load_run(path)
    try:
        policy, config, decision = run.greedy_policy(), run.config, run.decision
    finally:
        run.close()
    names = [Path(other).name for other in given]
    label = path.name if path.name and names.count(path.name) == 1 else str(path)
    robot = config.env
    if config.randomised:
        ranges = [
            f"{what} × U[{bounds[0]:g}, {bounds[1]:g}]"
            for what, bounds in (("friction", config.randomise_friction), ("mass", config.randomise_mass))
            if bounds is not None
        ]
        trained = f"randomised ({', '.join(ranges)}, drawn per {config.randomise_block:,}-decision block)"
    elif (robot.friction_scale, robot.mass_scale) == (1.0, 1.0):
        trained = "on the nominal robot"
    else:
        trained = "on one robot"
    if (robot.friction_scale, robot.mass_scale) != (1.0, 1.0):
        trained += f" (its scales: friction × {robot.friction_scale:g}, mass × {robot.mass_scale:g})"
    description = f"{config.agent}, {decision:,} decisions, seed {config.seed}, trained {trained}"
    return LearnedGait(label, description, robot, policy)
