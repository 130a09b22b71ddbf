"""The one reader of files a user names (configurations, sweep files, gait candidates, study tables, MJCF models):
regular files only, opened so that a FIFO cannot block, a size limit checked before reading, a nesting limit for
JSON and TOML, and one `CrawlerError` line naming the file for anything else.
"""

from __future__ import annotations

import errno
import json
import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Any, TypeAlias

from crawler.errors import CrawlerError, first_line

# A value as json.loads returns it and json.dumps takes it (json.dumps writes a tuple as a list).
JSONValue: TypeAlias = (
    bool | int | float | str | list["JSONValue"] | tuple["JSONValue", ...] | dict[str, "JSONValue"] | None
)

# Brackets deeper than this are no document of ours (ours nest 4 at most); parsers recurse per level, so a
# 5,000-deep file would be a RecursionError and thousands of traceback lines.
MAX_NESTING = 64
_READ_CHUNK = 1 << 20
# Strings (basic, with escapes, and TOML's literal ones) and comments hide brackets; brackets count.
_BRACKET_TOKENS = re.compile(r'"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}]')


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISLNK, "a symbolic link"),
    ):
        if test(mode):
            return name
    return "not a plain file"


def open_regular(path: Path, what: str, limit: int, write: bool = False, follow: bool = True) -> tuple[int, int]:
    """An open descriptor of the regular file `path` and its size, checked before a byte is read: O_NONBLOCK so
    that opening a FIFO returns at once, fstat for the file's kind, `limit` for its size. `write` opens it for
    writing too (a study's own table); `follow=False` refuses a symbolic link. The caller closes it."""
    flags = (os.O_RDWR if write else os.O_RDONLY) | os.O_NONBLOCK | os.O_CLOEXEC | (0 if follow else os.O_NOFOLLOW)
    try:
        descriptor = os.open(path, flags)
    except OSError as exc:
        if not follow and exc.errno == errno.ELOOP and os.path.islink(path):
            raise CrawlerError(f"{what} {path} is a symbolic link; only a plain file of its own is used") from None
        try:
            mode = os.stat(path).st_mode
        except OSError:
            mode = stat.S_IFREG
        if not stat.S_ISREG(mode):  # a socket (ENXIO) or a folder opened for writing (EISDIR)
            raise CrawlerError(f"{what} {path} is {_kind(mode)}, not a regular file") from None
        verb = "write" if write and exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM) else "read"
        raise CrawlerError(f"cannot {verb} {what} {path}: {exc.strerror or exc}") from None
    try:
        info = os.fstat(descriptor)
        if not stat.S_ISREG(info.st_mode):
            raise CrawlerError(f"{what} {path} is {_kind(info.st_mode)}, not a regular file")
        if info.st_size > limit:
            raise CrawlerError(f"{what} {path} is {info.st_size:,} bytes, more than the {limit:,} allowed")
    except BaseException:
        os.close(descriptor)
        raise
    return descriptor, info.st_size


def read_descriptor(descriptor: int, path: Path, what: str, limit: int) -> bytes:
    """Everything in an open regular file, from its start, refusing it if it holds (or grew to) over `limit`."""
    chunks, total = [], 0
    try:
        while chunk := os.pread(descriptor, min(_READ_CHUNK, limit + 1 - total), total):
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise CrawlerError(f"{what} {path} grew past the {limit:,} bytes allowed while it was read")
    except OSError as exc:
        raise CrawlerError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    return b"".join(chunks)


def read_bytes(path: Path, what: str, limit: int) -> bytes:
    """The bytes of the regular file `path`, at most `limit` of them; else one `CrawlerError` naming it.
    `what` names the file's role, with its article ("the configuration")."""
    descriptor, _ = open_regular(Path(path), what, limit)
    try:
        return read_descriptor(descriptor, Path(path), what, limit)
    finally:
        os.close(descriptor)


def decode(data: bytes, path: Path, what: str) -> str:
    """`data` as UTF-8 text, or a `CrawlerError` that says where it is not."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CrawlerError(f"{what} {path} is not UTF-8 text ({exc.reason} at byte {exc.start:,})") from None


def read_text(path: Path, what: str, limit: int) -> str:
    """The UTF-8 text of the regular file `path`, at most `limit` bytes (see `read_bytes`)."""
    return decode(read_bytes(path, what, limit), path, what)


def check_nesting(text: str, where: str, limit: int = MAX_NESTING) -> None:
    """Refuse JSON or TOML text whose brackets nest deeper than `limit`, before a recursive parser meets it."""
    if text.count("[") + text.count("{") <= limit:  # the common case: cannot be deeper, no scan needed
        return
    depth = 0
    for token in _BRACKET_TOKENS.finditer(text):
        bracket = token.group()
        if bracket in "[{":
            depth += 1
            if depth > limit:
                raise CrawlerError(f"{where} nests deeper than {limit} levels of brackets; no crawler file does")
        elif bracket in "]}":
            depth = max(depth - 1, 0)


def parse_json(text: str, where: str) -> JSONValue:
    """`text` parsed as JSON (nesting checked first); `where` names it in the one-line error."""
    check_nesting(text, where)
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:  # RecursionError: brackets the scan could not see, e.g. in a bad string
        raise CrawlerError(f"{where} is not valid JSON ({first_line(exc, 200)})") from None


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """`text` parsed as TOML (nesting checked first); `where` names it in the one-line error."""
    check_nesting(text, where)
    try:
        return tomllib.loads(text)
    except (ValueError, RecursionError) as exc:
        raise CrawlerError(f"{where} is not valid TOML ({first_line(exc, 200)})") from None


def read_document(path: Path, what: str, limit: int, toml: bool) -> Any:
    """A TOML (`toml`) or JSON file a user names, read and parsed by the rules above.

    Any, as `json.loads`: each caller checks the shape it needs (with isinstance, or by catching the
    KeyError or TypeError of a wrong one) and names the file in its error."""
    text = read_text(path, what, limit)
    where = f"{what} {path}"
    return parse_toml(text, where) if toml else parse_json(text, where)
