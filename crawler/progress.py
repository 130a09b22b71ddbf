"""The progress callback of the project's long phases (the oracle's walk and screening, a gait search): one
type, `(done, total)`, that the CLI's progress bar takes. A training run reports through its observer instead
(`crawler.runs.loop.RunObserver.on_evaluation`)."""

from __future__ import annotations

from collections.abc import Callable

# Called with (done, total); total None for an open-ended stage (a bar that counts without an end).
ProgressCallback = Callable[[int, int | None], None]
