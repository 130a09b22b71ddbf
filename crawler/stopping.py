"""Ctrl-C and SIGTERM, honoured within one decision everywhere.

`arm_for_the_command()` (the first thing `import crawler` does, in the `crawler` command only) makes both
signals end the process at once, in one line, while it is still importing: there is nothing to save yet.
`stops_raise()` (what the CLI runs every command under) makes both signals raise `Stopped` at once, like
Ctrl-C's KeyboardInterrupt. Inside `stops_deferred()` (a training session) a signal only sets a flag: the
training loop stops between two decisions and saves, and the loops that run many decisions inside one
(evaluations, oracle walks, replays) call `raise_if_stopped()` after each decision.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_requested: list[int] = []  # the first signal received while deferred
_raised: list[int] = []  # the signal a command is stopping for: a second one is the same stop, said once


class Stopped(BaseException):
    """A stop signal arrived; like KeyboardInterrupt, not an error. `signal` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signal = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signal  # 130 for SIGINT, 143 for SIGTERM, as a shell reports them


COMMAND_MODULES = ("crawler", "crawler.cli")  # `python -m` of these runs the command, as the `crawler` script does
_OPTIONS_WITH_VALUES = ("-W", "-X", "--check-hash-based-pycs")  # the interpreter's options whose value follows


def is_the_command(argv: list[str] | None = None) -> bool:
    """This process runs the `crawler` command (its script, `python -m crawler` or `python -m crawler.cli`), not
    a program that imports the package, nor one of a study's workers (`python -c ...`). `argv` is the
    interpreter's own command line (`sys.orig_argv`)."""
    arguments = list(getattr(sys, "orig_argv", sys.argv) if argv is None else argv)[1:]
    while arguments:
        argument = arguments.pop(0)
        if argument in ("-m", "-c"):
            return argument == "-m" and bool(arguments) and arguments[0] in COMMAND_MODULES
        if argument.startswith("-m"):  # -mcrawler
            return argument[2:] in COMMAND_MODULES
        if argument.startswith("-c") or argument == "-":
            return False
        if argument in _OPTIONS_WITH_VALUES:
            arguments = arguments[1:]
        elif not argument.startswith("-"):  # the script: the `crawler` entry point pip wrote
            return os.path.basename(argument) == "crawler"
    return False


def stop_line(command: str | None, signum: int) -> str:
    """The one line a stop prints."""
    return f"crawler{' ' + command if command else ''}: stopped by {signal.Signals(signum).name}\n"


def _command_named() -> str | None:
    return next((argument for argument in sys.argv[1:] if not argument.startswith("-")), None)


def _exit_at_once(signum: int, frame: FrameType | None) -> None:
    # Still importing (or past the command's end): nothing to save, and an exception raised inside an import or
    # a finaliser could be swallowed or print a traceback. Whatever the command printed is flushed first.
    if _raised:  # a second Ctrl-C after the command stopped: it is ending already, and has said so
        return
    for stream in (sys.stdout, sys.stderr):
        with suppress(Exception):  # a stream closed or mid-write: exiting is what matters
            stream.flush()
    with suppress(OSError):
        os.write(2, stop_line(_command_named(), signum).encode())
    os._exit(128 + signum)


def arm_for_the_command() -> None:
    """In the `crawler` command, a stop from now until `stops_raise` takes over ends the process in one line."""
    if is_the_command():
        for stop_signal in STOP_SIGNALS:
            signal.signal(stop_signal, _exit_at_once)


def _raise(signum: int, frame: FrameType | None) -> None:
    if _raised:  # a second Ctrl-C while the first is handled (workers ending, files closing): the same stop
        return
    _raised.append(signum)
    raise Stopped(signum)


def _defer(signum: int, frame: FrameType | None) -> None:
    if not _requested:
        _requested.append(signum)


@contextmanager
def _handlers(handler: Callable[[int, FrameType | None], None]) -> Iterator[None]:
    try:
        previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    except ValueError:  # not the main thread: signals cannot be caught here, leave them alone
        yield
        return
    try:
        yield
    finally:
        for s, handler_before in previous.items():
            signal.signal(s, handler_before)


@contextmanager
def stops_raise() -> Iterator[None]:
    """SIGINT and SIGTERM raise `Stopped` where the program is, once: in the `crawler` command a repeat, until
    it ends, is ignored (it printed a second stop line, or cut the cleanup of the first)."""
    _raised.clear()
    try:
        with _handlers(_raise):
            yield
    finally:
        # The command is ending for a stop: a repeat, even in the interpreter's exit, is ignored. A program that
        # calls the CLI in-process gets its own handling back, as it was.
        if _raised and is_the_command():
            with suppress(ValueError):  # not the main thread
                for stop_signal in STOP_SIGNALS:
                    signal.signal(stop_signal, signal.SIG_IGN)


@contextmanager
def stops_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM set a flag (`stop_requested`) instead; cleared on entry."""
    _requested.clear()
    with _handlers(_defer):
        yield


def stop_requested() -> int | None:
    """The signal received while deferred, or None."""
    return _requested[0] if _requested else None


def raise_if_stopped() -> None:
    """Raise `Stopped` if a deferred signal is waiting (called after each decision of a long inner loop)."""
    if _requested:
        raise Stopped(_requested[0])
