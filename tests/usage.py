"""The CLI's promise on bad input, checked in process: exit code 2 and exactly one line on stderr, no traceback."""

from __future__ import annotations

import pytest

from crawler.cli import main


def usage_error(args: list[str], capsys: pytest.CaptureFixture) -> str:
    """Run `crawler ARGS` in this process; its one stderr line, after checking the exit code is 2."""
    try:
        code = main(args)
    except SystemExit as exit_:  # argparse's own errors exit from inside main
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]
