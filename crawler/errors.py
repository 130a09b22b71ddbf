"""The project's own error type: what a user can cause (bad arguments, bad files), said so they can fix it.

The CLI turns a `CrawlerError` into one line on stderr and exit code 2.
"""


class CrawlerError(ValueError):
    """An invalid argument, file or configuration; the message says what to change."""
