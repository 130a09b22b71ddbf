"""`crawler replay`: replay a run's learned greedy gait into a rerun recording (and optionally a video)."""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
from pathlib import Path
from typing import Any

from crawler.cli import flags
from crawler.cli.console import installed_command
from crawler.errors import CrawlerError


def add_parser(commands: Any) -> None:
    parser = commands.add_parser("replay", help="replay a learned gait into a rerun recording", description=run.__doc__)
    parser.add_argument("run_dir", metavar="RUN_DIR", type=flags.text, help="a run folder written by crawler train")
    parser.add_argument(
        "--decisions", type=flags.decision_count(1), default=56, help="greedy decisions to replay (default 56)"
    )
    parser.add_argument("--output", type=flags.text, default=None, help="recording file (default RUN_DIR/replay.rrd)")
    parser.add_argument("--spawn", action="store_true", help="open the native rerun viewer (needs a display)")
    parser.add_argument("--web", action="store_true", help="serve rerun's web viewer on localhost")
    parser.add_argument(
        "--video", metavar="FILE", type=flags.text, default=None, help="also write an .mp4 (or .gif) of the gait"
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Replay a run's learned greedy gait and record it at physics rate for the rerun viewer."""
    from crawler.runs import RunFolder
    from crawler.runs.replay import replay

    if args.spawn and args.web:
        raise CrawlerError("choose one of --spawn and --web")
    if args.spawn and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise CrawlerError("--spawn needs a display; use --web, or open the file on a machine with one")
    folder = RunFolder.open(Path(args.run_dir), write=False)
    output = Path(args.output) if args.output else None
    result = replay(folder, args.decisions, output, Path(args.video) if args.video else None)
    unit, scale = result.env.shown_unit
    speed = f"{result.speed * scale:+.2f} {unit} per decision"
    if result.env.robot == "physics":  # the classic robot has no time
        speed += f", {result.speed_per_second * scale:+.2f} mm/s"
    print(f"replayed {result.decisions} greedy decisions ({result.frames} frames): {speed}")
    print(f"  recording: {result.recording}")
    if result.video:
        print(f"  video: {result.video}")
    viewer = installed_command("rerun")
    if args.spawn:
        subprocess.Popen([viewer, str(result.recording)], start_new_session=True)
    elif args.web:
        print("  serving the web viewer on localhost (Ctrl-C to stop)")
        with contextlib.suppress(KeyboardInterrupt):
            subprocess.run([viewer, "--web-viewer", "--bind", "127.0.0.1", str(result.recording)], check=False)
    else:
        print(f"  open it with: {viewer} {result.recording}   (or: {viewer} --web-viewer {result.recording})")
    return 0
