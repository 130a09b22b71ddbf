"""`python -m crawler`, and the `crawler` command's entry point: the same as `python -m crawler.cli`.

The command line loads when the command runs, not when this module is imported: a study's spawned workers run
the `crawler` script again (as `__mp_main__`) before their first cell, and need none of it (rerun, the viewer).
"""

from __future__ import annotations

import sys


def main() -> int:
    # Lazy: the command line (mujoco, the studies) loads when the command runs; see the module docstring
    from crawler.cli import main as run_command

    return run_command()


if __name__ == "__main__":
    sys.exit(main())
