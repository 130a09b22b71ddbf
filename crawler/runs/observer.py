"""What watches a training run: one object with named hooks, called at the run's boundaries only.

The loop calls an observer when a history chunk completes, after an evaluation, when a checkpoint is due and
at the end; between two decisions it asks only `should_stop`. So watching a run costs nothing per decision,
and the base class, whose hooks do nothing, is what a run without observers gets.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from crawler.runs.history import EvaluationRow
    from crawler.runs.loop import TrainingRun


class RunObserver:
    """The hooks of a training run (`TrainingRun.run(observer=...)`); override the ones you need.

    `checkpoint_interval` is read once when the run starts: `on_checkpoint_due` follows every
    `checkpoint_interval`-th decision (0: never).
    """

    checkpoint_interval: int = 0

    def on_start(self, run: TrainingRun) -> None:
        """The run is about to train (`run.decision` is where it starts)."""

    def on_chunk(self, first_decision: int, rewards: np.ndarray, poses: np.ndarray) -> None:
        """A history chunk completed: the rewards and poses of the decisions from `first_decision` on. It comes
        before the evaluation or checkpoint of that decision; the arrays are reused afterwards, so copy or
        write them here."""

    def on_evaluation(self, run: TrainingRun, row: EvaluationRow) -> None:
        """An evaluation completed (`row` is also `run.evaluations[-1]`)."""

    def on_checkpoint_due(self, run: TrainingRun) -> None:
        """A checkpoint is due (`run.state` is up to date)."""

    def should_stop(self) -> bool:
        """Asked between every two decisions: keep it to a flag check. True stops the run there."""
        return False

    def on_end(self, run: TrainingRun) -> None:
        """The run stopped training, whatever ended it (its total, a stop, an error)."""
