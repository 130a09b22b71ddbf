"""What a run keeps of its past: its evaluations (one `EvaluationRow`, one line of metrics.csv, each) and the size
of the chunks its per-decision rewards and poses are kept in. The loop, its checkpoints and the run folder share it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

# Decisions per history chunk: a checkpoint holds at most this many rows of rewards and poses.
HISTORY_CHUNK = 10_000


@dataclass
class EvaluationRow:
    """One line of metrics.csv: the state of learning at an evaluation point."""

    decision: int
    greedy_speed: float  # metres per decision
    exploration: float
    mean_reward: float  # over the last eval interval, metres per decision
    cumulative_reward: float
    cumulative_regret: float  # NaN when the optimal speed is unknown
    divergences: int


METRIC_COLUMNS = [f.name for f in dataclasses.fields(EvaluationRow)]
# metrics.csv names each column with its unit ("m" on the physics robot, "px" on the classic one).
_COLUMN_UNITS = {
    "greedy_speed": "{unit}_per_decision",
    "mean_reward": "{unit}_per_decision",
    "cumulative_reward": "{unit}",
    "cumulative_regret": "{unit}",
}


def metrics_header(unit: str) -> str:
    """metrics.csv's header line: the EvaluationRow fields, each measured one with its unit in its name."""
    units = {name: "_" + pattern.format(unit=unit) for name, pattern in _COLUMN_UNITS.items()}
    names = [name + units.get(name, "") for name in METRIC_COLUMNS]
    return ",".join(names) + "\n"
