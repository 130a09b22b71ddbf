"""The project's own error type: what a user can cause (bad arguments, bad files), said so they can fix it.

The CLI turns a `CrawlerError` into one line on stderr and exit code 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class CrawlerError(ValueError):
    """An invalid argument, file or configuration; the message says what to change."""


def first_line(exc: BaseException, limit: int | None = None) -> str:
    """The first non-blank line of `exc`'s message (at most `limit` characters), else its type's name: libraries'
    multi-line errors (rerun, ffmpeg) as the one line a `CrawlerError` may say."""
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return lines[0][:limit] if lines else type(exc).__name__


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """' (did you mean 'X'?)' for the choice closest to a mistyped `word`, else ''."""
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_names(kind: str, names: Iterable[str], choices: Iterable[str]) -> None:
    """A `CrawlerError` for the first of `names` not among `choices`: "unknown agent 'rmx' (did you mean 'rmax'?);
    choose one of …", the one message for every mistyped name."""
    choices = list(choices)
    for name in names:
        if name not in choices:
            hint = did_you_mean(name, choices)
            raise CrawlerError(f"unknown {kind} {name!r}{hint}; choose one of {', '.join(choices)}")
