"""Ctrl-C and SIGTERM, honoured within one decision everywhere.

`stops_raise()` (what the CLI runs every command under) makes both signals raise `Stopped` at once, like
Ctrl-C's KeyboardInterrupt. Inside `stops_deferred()` (a training session) a signal only sets a flag: the
training loop stops between two decisions and saves, and the loops that run many decisions inside one
(evaluations, oracle walks, replays) call `raise_if_stopped()` after each decision.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_requested: list[int] = []  # the first signal received while deferred


class Stopped(BaseException):
    """A stop signal arrived; like KeyboardInterrupt, not an error. `signal` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signal = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signal  # 130 for SIGINT, 143 for SIGTERM, as a shell reports them


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Stopped(signum)


def _defer(signum: int, frame: FrameType | None) -> None:
    if not _requested:
        _requested.append(signum)


@contextmanager
def _handlers(handler: object) -> Iterator[None]:
    try:
        previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}  # type: ignore[arg-type]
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
    """SIGINT and SIGTERM raise `Stopped` where the program is."""
    with _handlers(_raise):
        yield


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
