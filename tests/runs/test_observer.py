"""The observer protocol of a training run: what the loop tells an observer and when, and a session's own
observers beside yours."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from crawler.envs import EnvConfig
from crawler.runs import EvaluationRow, RunConfig, RunObserver, TrainingRun, start_session

CLASSIC = EnvConfig(robot="classic")


class Log(RunObserver):
    """Writes down every hook the run calls, and stops the run at `stop_at` (if given)."""

    def __init__(self, checkpoint_interval: int = 0, stop_at: int | None = None) -> None:
        self.checkpoint_interval = checkpoint_interval
        self.stop_at = stop_at
        self.run: TrainingRun | None = None
        self.calls: list[tuple[str, int]] = []

    def on_start(self, run: TrainingRun) -> None:
        self.run = run
        self.calls.append(("start", run.decision))

    def on_chunk(self, first_decision: int, rewards: np.ndarray, poses: np.ndarray) -> None:
        self.calls.append(("chunk", first_decision))

    def on_evaluation(self, run: TrainingRun, row: EvaluationRow) -> None:
        self.calls.append(("evaluation", row.decision))

    def on_checkpoint_due(self, run: TrainingRun) -> None:
        self.calls.append(("checkpoint", run.decision))

    def should_stop(self) -> bool:
        return self.stop_at is not None and self.run is not None and self.run.decision >= self.stop_at

    def on_end(self, run: TrainingRun) -> None:
        self.calls.append(("end", run.decision))


def test_the_loop_calls_each_hook_at_its_boundary() -> None:
    run = TrainingRun.from_config(RunConfig(agent="qlearning", decisions=250, eval_interval=100, env_config=CLASSIC))
    log = Log(checkpoint_interval=120)
    try:
        assert run.run(observer=log)
    finally:
        run.close()
    assert log.calls == [
        ("start", 0),
        ("evaluation", 100),
        ("checkpoint", 120),
        ("evaluation", 200),
        ("checkpoint", 240),
        ("end", 250),
    ]


def test_a_run_without_observers_trains_the_same() -> None:
    config = RunConfig(agent="qlearning", decisions=300, eval_interval=100, env_config=CLASSIC)
    runs = [TrainingRun.from_config(config) for _ in range(2)]
    try:
        assert runs[0].run() and runs[1].run(observer=Log(checkpoint_interval=50))
        assert runs[0].metrics_csv() == runs[1].metrics_csv()
        assert np.array_equal(runs[0].agent.q_values(), runs[1].agent.q_values())
    finally:
        for run in runs:
            run.close()


def test_your_observer_sees_a_session_and_can_stop_it(tmp_path: Path) -> None:
    log = Log(stop_at=150)
    config = RunConfig(agent="qlearning", decisions=400, eval_interval=100, env_config=CLASSIC)
    result = start_session(config, tmp_path / "run", record=False, checkpoint_interval=1_000, observers=[log])
    assert not result.completed and result.stop_signal is None and result.run.decision == 150
    assert log.calls == [("start", 0), ("evaluation", 100), ("end", 150)]
    # The session's own observers ended too: the final checkpoint and metrics are there.
    assert TrainingRun.from_checkpoint(tmp_path / "run" / "checkpoint.npz").decision == 150
    assert (tmp_path / "run" / "metrics.csv").read_text().count("\n") == 2  # header and the evaluation at 100
