"""What the CLI shows a user: exit codes, the names of installed commands in printed hints, and a progress bar."""

from __future__ import annotations

import contextlib
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

EXIT_USAGE = 2  # bad input: one line on stderr
EXIT_SIGINT, EXIT_SIGTERM = 130, 143  # stopped by Ctrl-C / SIGTERM, after saving


def installed_command(name: str) -> str:
    """`name` if it is on PATH, else its full path beside this Python (an unactivated virtual environment)."""
    if shutil.which(name):
        return name
    beside = Path(sys.executable).parent / name
    return str(beside) if beside.exists() else name


@contextlib.contextmanager
def phase_progress(description: str) -> Iterator[Callable[[int, int], None] | None]:
    """A rich progress bar on stderr for a long phase, as a callback `(done, total)`; None when stderr is not a
    terminal (logs and pipes get the result lines only)."""
    if not sys.stderr.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    columns = (TextColumn(description), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=True) as progress:
        task = progress.add_task(description, total=None)

        def update(done: int, total: int) -> None:
            progress.update(task, completed=done, total=total)

        yield update


class TrainingProgress:
    """A rich progress bar with the live greedy speed; silent when disabled."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._progress: Any = None
        self._task: Any = None

    def __enter__(self) -> TrainingProgress:
        return self

    def update(self, run: Any, row: Any) -> None:
        if not self.enabled:
            return
        if self._progress is None:  # started by the first evaluation, so errors before it print alone
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._progress = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("greedy speed {task.fields[speed]}"),
                TimeRemainingColumn(),
                transient=True,
            )
            self._progress.__enter__()
        if self._task is None:
            self._task = self._progress.add_task(run.config.agent, total=run.config.decisions, speed="-")
        unit, scale = run.config.env.shown_unit
        speed = f"{row.greedy_speed * scale:+.2f} {unit}/decision" if row is not None else "-"
        self._progress.update(self._task, completed=run.decision, speed=speed)

    def __exit__(self, *exc: object) -> None:
        if self._progress is not None:
            self._progress.__exit__(*exc)
