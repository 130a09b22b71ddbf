"""The viewer flags of `crawler train` and `crawler replay`: `--spawn` (the native rerun viewer), `--web` (rerun's
web viewer on localhost) and `--port` (the web viewer's port), checked before any work starts."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

from crawler import stopping
from crawler.cli import flags
from crawler.cli.console import installed_command
from crawler.errors import CrawlerError
from crawler.record import LiveView, free_port

DEFAULT_WEB_PORT = 9090  # rerun's own default for its web viewer
STOPS = (KeyboardInterrupt, stopping.Stopped)  # how Ctrl-C and SIGTERM reach a command


def add_viewer_flags(parser: argparse.ArgumentParser, what: str) -> None:
    """--spawn, --web and --port; `what` says what the viewer shows (for the help)."""
    group = parser.add_argument_group("viewer")
    group.add_argument("--spawn", action="store_true", help=f"show {what} in the native rerun viewer (needs a display)")
    group.add_argument(
        "--web", action="store_true", help=f"show {what} in rerun's web viewer, served on localhost (prints its URL)"
    )
    group.add_argument(
        "--port",
        type=flags.bounded_int(1, 65535),
        default=None,
        help=f"the web viewer's port on 127.0.0.1 (default {DEFAULT_WEB_PORT}; with --web only)",
    )


def check_port_free(port: int) -> None:
    """A `CrawlerError` unless nothing listens on 127.0.0.1:`port`."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            raise CrawlerError(f"port {port} on 127.0.0.1 is in use; choose another with --port") from None


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def live_view(args: argparse.Namespace) -> LiveView | None:
    """The viewer the flags ask for, its ports checked, or None; a `CrawlerError` for flags that cannot work."""
    if args.spawn and args.web:
        raise CrawlerError("choose one of --spawn and --web")
    if args.port is not None and not args.web:
        raise CrawlerError("--port is the web viewer's port: give it with --web")
    if args.spawn:
        if not has_display():
            raise CrawlerError("--spawn needs a display; use --web, or open the file on a machine with one")
        return LiveView("spawn", grpc_port=free_port())
    if args.web:
        web_port = args.port if args.port is not None else DEFAULT_WEB_PORT
        check_port_free(web_port)
        return LiveView("web", grpc_port=free_port(), web_port=web_port)
    return None


def serve_files(view: LiveView, files: list[Path]) -> int:
    """Serve recording `files` to the viewer of `view` with rerun's own program; for the web viewer, until
    Ctrl-C. Returns the exit code: 0, or 2 when the viewer could not start."""
    viewer = installed_command("rerun")
    if view.kind == "spawn":
        subprocess.Popen([viewer, *map(str, files)], start_new_session=True)
        return 0
    command = [
        viewer,
        "--web-viewer",
        "--bind",
        "127.0.0.1",
        "--web-viewer-port",
        str(view.web_port),
        "--port",
        str(view.grpc_port),
        *map(str, files),
    ]
    print(f"  web viewer: {view.page_url}   (Ctrl-C to stop)", flush=True)
    # A session of its own: the `rerun` entry point runs the viewer binary as its child, and stopping only the
    # entry point would leave the binary serving; the whole group is stopped.
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        _, errors = process.communicate()
    except STOPS:  # Ctrl-C or SIGTERM: the user is done looking
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGTERM)
        process.wait()
        return 0
    lines = [line for line in (errors or "").splitlines() if line.strip()]
    raise CrawlerError(f"the web viewer stopped: {lines[-1] if lines else f'exit {process.returncode}'}")


def wait_for_ctrl_c(view: LiveView) -> None:
    """Keep the in-process web viewer of a finished run up until Ctrl-C."""
    print(f"  still serving the web viewer: {view.page_url}   (Ctrl-C to stop)", flush=True)
    with contextlib.suppress(*STOPS):
        while True:
            time.sleep(3600)
