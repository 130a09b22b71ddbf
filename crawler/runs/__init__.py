"""Training runs: their configuration and its one check (`config`), the one training loop and what watches it
(`loop`), the history it keeps (`history`), the checkpoint format (`checkpoint`), run
folders, sessions with signals and recordings (`session`), learning-curve measures (`curves`) and replays of
a learned gait (`replay`).

Names load on first use, so that reading a configuration does not import rerun (0.5 s of every command).
"""

from __future__ import annotations

from crawler.lazy import lazy_face

_FACE = {
    "RunConfig": "config",
    "agent_for": "config",
    "load_run_config": "config",
    "prepare": "config",
    "decisions_to_forward": "curves",
    "decisions_to_stable": "curves",
    "RunFolder": "folder",
    "load_run": "folder",
    "METRIC_COLUMNS": "history",
    "EvaluationRow": "history",
    "TrainingRun": "loop",
    "one_blas_thread": "loop",
    "RunObserver": "loop",
    "SessionResult": "session",
    "TrainingSession": "session",
    "resume_session": "session",
    "start_session": "session",
}

__all__ = sorted(_FACE)

__getattr__ = lazy_face(__name__, _FACE)
