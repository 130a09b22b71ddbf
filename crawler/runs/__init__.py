"""Training runs: their configuration and its one check (`config`), the one training loop (`loop`),
checkpoint files, run folders, sessions with signals and recordings (`session`), learning-curve measures
(`curves`) and replays of a learned gait (`replay`).
"""

from crawler.runs.config import RunConfig, agent_for, prepare
from crawler.runs.curves import decisions_to_forward, decisions_to_stable
from crawler.runs.folder import RunFolder, load_run
from crawler.runs.loop import METRIC_COLUMNS, EvaluationRow, TrainingRun, one_blas_thread
from crawler.runs.session import SessionResult, resume_session, start_session

__all__ = [
    "METRIC_COLUMNS",
    "EvaluationRow",
    "RunConfig",
    "RunFolder",
    "SessionResult",
    "TrainingRun",
    "agent_for",
    "decisions_to_forward",
    "decisions_to_stable",
    "load_run",
    "one_blas_thread",
    "prepare",
    "resume_session",
    "start_session",
]
