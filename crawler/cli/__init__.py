"""The `crawler` command line: one module per command; flags come from their sources (`flags`), and a user
error becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import sys
from collections.abc import Callable, Sequence

import crawler
from crawler import stopping
from crawler.cli import bench, compare, demo, gait_search, lecture, optimal, replay, sweep, train, transfer
from crawler.cli.console import EXIT_SIGINT, EXIT_USAGE
from crawler.cli.flags import Parser
from crawler.envs.physics import mujoco_warnings
from crawler.errors import CrawlerError
from learners import LearnerConfigError

# A write that did not land for want of space: a full disk or device, a file-size limit, a quota.
FULL_DEVICE = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
COMMANDS = (train, replay, optimal, compare, sweep, lecture, demo, bench, transfer, gait_search)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="crawler", description="A MuJoCo crawler robot that learns to crawl.")
    parser.add_argument("--version", action="version", version=f"crawler {crawler.__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    commands.required = True
    for command in COMMANDS:
        command.add_parser(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.handler

    warnings_before = mujoco_warnings()[0]
    code = _run(handler, args)
    if code != EXIT_USAGE:  # an error line already says what went wrong; one line is the promise
        _summarise_mujoco_warnings(args.command, warnings_before)
    return code


def _run(handler: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    try:
        with stopping.stops_raise():
            code = handler(args)
            sys.stdout.flush()  # a full stdout (`> /dev/full`) fails here, not silently at exit
            return code
    except stopping.Stopped as stop:  # outside a training loop (which saves and exits by itself): nothing to keep
        sys.stderr.write(stopping.stop_line(args.command, stop.signal))
        return stop.exit_code
    except (CrawlerError, LearnerConfigError) as exc:
        sys.stderr.write(f"crawler {args.command}: error: {exc}\n")
        return EXIT_USAGE
    except BrokenPipeError:  # output piped into `head` and the like: not an error of ours
        sys.stderr.close()
        return 0
    except OSError as exc:
        if exc.errno not in FULL_DEVICE:
            raise
        _drop_stdout()
        sys.stderr.write(f"crawler {args.command}: error: cannot write the output: {exc.strerror}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:  # outside a training loop (which saves and exits by itself): nothing to keep
        sys.stderr.write(f"crawler {args.command}: interrupted\n")
        return EXIT_SIGINT


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's flush at exit does not fail on what is still buffered."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


def _summarise_mujoco_warnings(command: str, before: int) -> None:
    """One line for all of MuJoCo's warnings during the command (a diverging model warns on every step)."""
    count, last = mujoco_warnings()
    if count > before and not sys.stderr.closed:
        sys.stderr.write(f"crawler {command}: MuJoCo warned {count - before:,} time(s); the last: {last}\n")
