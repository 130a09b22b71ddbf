"""How to call the project's console scripts (crawler, rerun) in the lines we print for users."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path


def installed_command(name: str) -> str:
    """`name` if it is on PATH, else its full path beside this Python (an unactivated virtual environment)."""
    if shutil.which(name):
        return name
    beside = Path(sys.executable).parent / name
    return str(beside) if beside.exists() else name
