"""Measures of a learning curve (greedy speed at each evaluation): when it first moved forward, and from when
it stayed above a target. Used by the training summary and by every study.
"""

from __future__ import annotations

import numpy as np

FORWARD_SPEED = 0.0005  # metres per decision: a greedy gait faster than this counts as crawling forward


def decisions_to_stable(decisions: np.ndarray, speeds: np.ndarray, target: float) -> int | None:
    """First evaluation decision from which every later greedy speed is >= target; None if the last is below."""
    first = None
    # Walk back from the end: the answer is the start of the final run of evaluations at or above target.
    for decision, speed in zip(decisions[::-1], speeds[::-1], strict=True):
        if not speed >= target:  # NaN counts as below
            break
        first = int(decision)
    return first


def decisions_to_forward(decisions: np.ndarray, speeds: np.ndarray, speed: float = FORWARD_SPEED) -> int | None:
    """First evaluation decision whose greedy speed exceeds `speed`, or None."""
    above = np.flatnonzero(np.asarray(speeds) > speed)
    return int(decisions[above[0]]) if len(above) else None
