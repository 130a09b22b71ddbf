"""A training session as `crawler train` runs it: run folder, recording, checkpoints and signals.

`start_session` begins a new run in a new folder, `resume_session` continues one; both train with the one loop
(`TrainingRun.run`). Ctrl-C or SIGTERM stop between decisions, write a final checkpoint, flush metrics and
recording, and leave a resumable folder.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

import learners
from crawler import stopping
from crawler.atomic import append_text, write_text_atomically
from crawler.envs import scene
from crawler.errors import CrawlerError
from crawler.record import LiveView, Recording, training_blueprint
from crawler.runs.config import DEFAULT_CHECKPOINT_INTERVAL, RunConfig
from crawler.runs.folder import RunFolder
from crawler.runs.loop import EvaluationRow, TrainingRun


@dataclass
class SessionResult:
    """How a session ended: the run (closed), its folder, whether it reached its total or which signal stopped
    it, and what this session did."""

    run: TrainingRun
    folder: RunFolder
    completed: bool
    stop_signal: int | None
    decisions_this_session: int
    seconds: float
    recordings: list[Path]


class _RecordingSink:
    """Feeds a `Recording` from the run's history in batches: one per evaluation, and the rest of a history
    chunk as it completes.

    The tables (Q, visits, greedy action) go in at every `TABLE_EVERY`-th evaluation and at the end: each
    snapshot costs about a millisecond in rerun's tensor encoding, the per-decision data much less.
    """

    TABLE_EVERY = 5

    def __init__(self, recording: Recording, run: TrainingRun) -> None:
        self.recording, self.run = recording, run
        self.logged_decisions = run.decision
        self.evaluations = 0
        self.tables_at = -1

    def on_chunk(self, first_decision: int, rewards: np.ndarray, poses: np.ndarray) -> None:
        """Log what is not logged yet of a history chunk starting at `first_decision` (a chunk that never
        reached the sink, when writing it failed, stays a gap)."""
        done = max(0, self.logged_decisions - first_decision)
        if done < len(rewards):
            self.recording.log_decisions(first_decision + done, rewards[done:], poses[done:])
        self.logged_decisions = first_decision + len(rewards)

    def on_evaluation(self, row: EvaluationRow) -> None:
        run = self.run
        self.on_chunk(run.history_start, run.recent_rewards(), run.recent_poses())
        self.recording.log_evaluations(
            [row.decision],
            {
                "greedy_speed": [row.greedy_speed],
                "exploration": [row.exploration],
                "cumulative_reward": [row.cumulative_reward],
                "cumulative_regret": [row.cumulative_regret],
            },
        )
        self.evaluations += 1
        if self.evaluations % self.TABLE_EVERY == 0:
            self._log_tables()

    def _log_tables(self) -> None:
        run, env = self.run, self.run.env
        policy = run.last_policy if run.last_policy is not None else run.greedy_policy()
        shape = (env.arm_buckets, env.hand_buckets)
        weights = run.agent.weights() if isinstance(run.agent, learners.FeatureAgent) else None
        self.recording.log_tables(
            run.decision, run.agent.q_values(), run.agent.visit_counts(), policy, env.action_masks, shape, weights
        )
        self.tables_at = run.decision

    def close(self) -> None:
        run = self.run
        self.on_chunk(run.history_start, run.recent_rewards(), run.recent_poses())
        if self.tables_at != run.decision:
            self._log_tables()
        self.recording.close()


ProgressCallback = Callable[[TrainingRun, EvaluationRow | None], None]


def start_session(
    config: RunConfig,
    folder_path: Path,
    *,
    record: bool = True,
    live: LiveView | None = None,
    checkpoint_interval: int = DEFAULT_CHECKPOINT_INTERVAL,
    optimal_speed_for: Callable[[RunConfig], float | None] | None = None,
    on_progress: ProgressCallback | None = None,
) -> SessionResult:
    """Start a new run of `config` in a new (or empty) folder, train it to its total, save everything on the way.

    The configuration is checked in full and the folder made before `optimal_speed_for` (the yardstick for
    regret, which may take seconds to solve) is asked.
    """
    run = TrainingRun.from_config(config)
    folder = None
    try:
        folder = RunFolder.create(folder_path)
        run.optimal_speed = optimal_speed_for(config) if optimal_speed_for is not None else None
        # What ran, defaults resolved (a derived reward bound, a feature set): `train --config` repeats it.
        effective = {"hyperparameters": run.agent.hyperparameters()}
        folder.write_config(config, {"recording_id": str(uuid.uuid4()), "effective": effective})
        run.save_checkpoint(folder.checkpoint_file)
    except BaseException:
        run.close()
        if folder is not None:
            folder.release()
        raise
    return _train(run, folder, record, live, checkpoint_interval, on_progress)


def resume_session(
    folder_path: Path,
    *,
    decisions: int | None = None,
    record: bool = True,
    live: LiveView | None = None,
    checkpoint_interval: int = DEFAULT_CHECKPOINT_INTERVAL,
    on_progress: ProgressCallback | None = None,
) -> SessionResult:
    """Continue the run in `folder_path` from its checkpoint, to `decisions` in all (default: its own total).

    A resumed run keeps the yardstick of its checkpoint.
    """
    folder = RunFolder.open(folder_path)
    run = None
    try:
        config = folder.read_config()
        if decisions is not None:
            config = dataclasses.replace(config, decisions=decisions)
        run = TrainingRun.from_checkpoint(folder.checkpoint_file, config)
        if run.decision >= config.decisions and not run.pending_evaluation:
            raise CrawlerError(
                f"the run is already at decision {run.decision} of {config.decisions}; "
                "pass --decisions above that to continue it"
            )
        folder.update_config(config)  # the new total, so a later plain --resume continues to it
    except BaseException:
        if run is not None:
            run.close()
        folder.release()
        raise
    return _train(run, folder, record, live, checkpoint_interval, on_progress)


def _train(
    run: TrainingRun,
    folder: RunFolder,
    record: bool,
    live: LiveView | None,
    checkpoint_interval: int,
    on_progress: ProgressCallback | None,
) -> SessionResult:
    # Deferred from before the recording opens through the final save: a signal while the recording opens
    # stops the run at its first decision with the resume line, and a second Ctrl-C cannot cut the save short.
    with stopping.stops_deferred():
        sink = None
        if record:
            recording_id = folder.read_document().get("recording_id", str(uuid.uuid4()))
            try:
                path = folder.recording_file(run.decision)
                shown_unit, scale = run.config.env_config.shown_unit
                blueprint = partial(
                    training_blueprint,
                    feature_weights=isinstance(run.agent, learners.FeatureAgent),
                    unit=run.config.env_config.unit,
                    shown_unit=shown_unit,
                )
                recording = Recording(
                    path,
                    run.env.visual_model(),
                    recording_id,
                    blueprint,
                    distance_scale=scale,
                    live=live,
                    floor_marks=scene.floor_marks(),
                )
            except BaseException:
                run.close()
                folder.release()
                raise
            sink = _RecordingSink(recording, run)

        # metrics.csv is written whole once (a resumed run's drops rows a crash left after its checkpoint),
        # then appended to: a save costs the same at the end of a long run as at its start.
        metrics_rows = [len(run.evaluations)]

        def save() -> None:
            if sink is not None:
                sink.recording.flush_tables()
            run.save_checkpoint(folder.checkpoint_file)
            append_text(folder.metrics_file, run.metrics_rows(metrics_rows[0]))
            metrics_rows[0] = len(run.evaluations)

        def on_chunk(first_decision: int, rewards: np.ndarray, poses: np.ndarray) -> None:
            folder.write_history_chunk(first_decision, rewards, poses)
            if sink is not None:
                sink.on_chunk(first_decision, rewards, poses)

        def on_evaluation(row: EvaluationRow) -> None:
            if sink is not None:
                sink.on_evaluation(row)
            if on_progress is not None:
                on_progress(run, row)

        start_decision = run.decision
        began = time.perf_counter()
        try:
            write_text_atomically(folder.metrics_file, run.metrics_csv())
            completed = run.run(
                should_stop=lambda: stopping.stop_requested() is not None,
                on_evaluation=on_evaluation,
                on_checkpoint=save,
                checkpoint_interval=checkpoint_interval,
                on_chunk=on_chunk,
            )
        finally:
            # Whatever ended the loop (done, a signal, an error), keep what was learnt, then let go of it all.
            with contextlib.ExitStack() as cleanup:
                cleanup.callback(folder.release)
                cleanup.callback(run.close)
                if sink is not None:
                    cleanup.callback(sink.close)
                save()
        stop_signal = stopping.stop_requested()
    seconds = time.perf_counter() - began
    return SessionResult(
        run,
        folder,
        completed,
        stop_signal,
        run.decision - start_decision,
        seconds,
        folder.recordings() if record else [],
    )
