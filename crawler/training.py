"""A training session as `crawler train` runs it: run folder, recording, checkpoints, signals, progress.

The loop itself is `TrainingRun.run`; this module wires it to files and to the user. Ctrl-C or SIGTERM stop
between decisions, write a final checkpoint, flush metrics and recording, and leave a resumable folder.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

import numpy as np

from crawler.atomic import write_text_atomically
from crawler.compare import decisions_to_forward
from crawler.errors import CrawlerError
from crawler.executables import installed_command
from crawler.experiment import EvaluationRow, RunConfig, TrainingRun
from crawler.record import Recording, training_blueprint
from crawler.run_folder import RunFolder

EXIT_SIGINT, EXIT_SIGTERM = 130, 143


@dataclass
class SessionResult:
    run: TrainingRun
    folder: RunFolder
    completed: bool
    stop_signal: int | None
    decisions_this_session: int
    seconds: float
    recordings: list[Path]


class _StopRequest:
    """Remembers the first SIGINT/SIGTERM; the loop polls it between decisions."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self) -> bool:
        return self.signal is not None

    def handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signal is None:
            self.signal = signum


@contextmanager
def _catch_stop_signals(stop: _StopRequest) -> Iterator[None]:
    previous = {s: signal.signal(s, stop.handle) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


class _RecordingSink:
    """Feeds a `Recording` from the run's history in batches, one batch per evaluation.

    The tables (Q, visits, greedy action) go in at every `TABLE_EVERY`-th evaluation and at the end: each
    snapshot costs about a millisecond in rerun's tensor encoding, the per-decision data much less.
    """

    TABLE_EVERY = 5

    def __init__(self, recording: Recording, run: TrainingRun) -> None:
        self.recording, self.run = recording, run
        self.logged_decisions = run.decision
        self.evaluations = 0
        self.tables_at = -1

    def on_evaluation(self, row: EvaluationRow) -> None:
        run, start = self.run, self.logged_decisions
        self.recording.log_decisions(start, run.rewards[start : run.decision], run.qpos[start : run.decision])
        self.logged_decisions = run.decision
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
        policy = run.greedy_policy if run.greedy_policy is not None else run.agent.greedy_policy(env.action_masks)
        shape = (env.arm_buckets, env.hand_buckets)
        self.recording.log_tables(run.decision, run.agent.q_values(), run.agent.visit_counts(), policy, shape)
        self.tables_at = run.decision

    def close(self) -> None:
        run, start = self.run, self.logged_decisions
        self.recording.log_decisions(start, run.rewards[start : run.decision], run.qpos[start : run.decision])
        if self.tables_at != run.decision:
            self._log_tables()
        self.recording.close()


def train_session(
    config: RunConfig | None,
    folder_path: Path,
    *,
    resume: bool = False,
    decisions: int | None = None,
    record: bool = True,
    checkpoint_interval: int = 1000,
    optimal_speed_for: Callable[[RunConfig], float | None] | None = None,
    on_progress: Callable[[TrainingRun, EvaluationRow | None], None] | None = None,
) -> SessionResult:
    """Start (or resume) a run in `folder_path`, train to its total, and save everything on the way out.

    `optimal_speed_for` gives the yardstick for regret; it is asked only for a new run, after the folder is
    known to be usable (a resumed run keeps the yardstick of its checkpoint).
    """
    if resume:
        folder = RunFolder.open(folder_path)
        config = folder.read_config()
        if decisions is not None:
            config = dataclasses.replace(config, decisions=decisions)
        run = TrainingRun.from_checkpoint(folder.checkpoint_file, config)
        if run.decision >= config.decisions:
            run.close()
            raise CrawlerError(
                f"the run is already at decision {run.decision} of {config.decisions}; "
                "pass --decisions above that to continue it"
            )
        folder.update_config(config)  # the new total, so a later plain --resume continues to it
    else:
        assert config is not None
        config.validate()
        folder = RunFolder.create(folder_path)
        optimal_speed = optimal_speed_for(config) if optimal_speed_for is not None else None
        run = TrainingRun(config, optimal_speed=optimal_speed)
        folder.write_config(config, {"recording_id": str(uuid.uuid4())})
        run.save_checkpoint(folder.checkpoint_file)

    sink = None
    if record:
        recording_id = json.loads(folder.config_file.read_text()).get("recording_id", str(uuid.uuid4()))
        recording = Recording(
            folder.recording_file(run.decision),
            run.env.physics.model,
            recording_id,
            training_blueprint,
        )
        sink = _RecordingSink(recording, run)

    def save() -> None:
        if sink is not None:
            sink.recording.flush_tables()
        run.save_checkpoint(folder.checkpoint_file)
        write_text_atomically(folder.metrics_file, run.metrics_csv())

    def on_evaluation(row: EvaluationRow) -> None:
        if sink is not None:
            sink.on_evaluation(row)
        if on_progress is not None:
            on_progress(run, row)

    stop = _StopRequest()
    start_decision = run.decision
    began = time.perf_counter()
    # The handlers stay in place through the final save, so a second Ctrl-C cannot cut it short.
    with _catch_stop_signals(stop):
        try:
            completed = run.run(
                should_stop=stop,
                on_evaluation=on_evaluation,
                on_checkpoint=save,
                checkpoint_interval=checkpoint_interval,
            )
        finally:
            # Whatever ended the loop (done, a signal, an error), keep what was learnt.
            save()
            if sink is not None:
                sink.close()
            run.close()
    seconds = time.perf_counter() - began
    return SessionResult(
        run,
        folder,
        completed,
        stop.signal,
        run.decision - start_decision,
        seconds,
        folder.recordings() if record else [],
    )


def exit_code(result: SessionResult) -> int:
    if result.stop_signal == signal.SIGINT:
        return EXIT_SIGINT
    if result.stop_signal == signal.SIGTERM:
        return EXIT_SIGTERM
    return 0


def summary_lines(result: SessionResult) -> list[str]:
    run, folder = result.run, result.folder
    last = run.evaluations[-1] if run.evaluations else None
    rate = result.decisions_this_session / result.seconds if result.seconds > 0 else float("nan")
    lines = []
    if result.completed:
        lines.append(f"trained {run.config.agent} for {run.decision} decisions ({rate:.0f} decisions/s)")
    else:
        lines.append(f"stopped at decision {run.decision} of {run.config.decisions}; checkpoint written")
    if last is not None:
        lines.append(f"  greedy speed: {last.greedy_speed * 1000:+.2f} mm per decision")
    first = decisions_to_forward(
        np.array([row.decision for row in run.evaluations]), np.array([row.greedy_speed for row in run.evaluations])
    )
    lines.append(f"  first forward gait at decision {first}" if first else "  no forward gait yet")
    if np.isfinite(last.cumulative_regret if last else np.nan):
        lines.append(f"  cumulative regret: {last.cumulative_regret:.3f} m")  # type: ignore[union-attr]
    if run.env.divergences:
        lines.append(f"  physics divergences recovered: {run.env.divergences}")
    lines.append(f"  run folder: {folder.path}")
    for path in result.recordings:
        lines.append(f"  recording: {path}   (open with: {installed_command('rerun')} {path})")
    if result.completed:
        lines.append(f"  replay the gait: {installed_command('crawler')} replay {folder.path}")
    else:
        lines.append(f"  resume with: {installed_command('crawler')} train --resume {folder.path}")
    return lines


def print_summary(result: SessionResult) -> None:
    stream = sys.stdout if result.completed else sys.stderr
    for line in summary_lines(result):
        print(line, file=stream)
