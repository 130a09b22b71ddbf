"""The project's own error type: what a user can cause (bad arguments, bad files), said so they can fix it.

The CLI turns a `CrawlerError` into one line on stderr and exit code 2.
"""


class CrawlerError(ValueError):
    """An invalid argument, file or configuration; the message says what to change."""


def first_line(exc: BaseException, limit: int | None = None) -> str:
    """The first non-blank line of `exc`'s message (at most `limit` characters), else its type's name: libraries'
    multi-line errors (rerun, ffmpeg) as the one line a `CrawlerError` may say."""
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return lines[0][:limit] if lines else type(exc).__name__
