"""What a training recording keeps of a long run: the poses of some decisions (`recorded_poses`), and evenly
spread points of a growing row (`thinned`)."""

from __future__ import annotations

import numpy as np

# A training recording holds the pose of every decision of the first POSES_IN_FULL, then of the last
# POSE_WINDOW of every POSE_PERIOD decisions (the gait as it was then): a long run's file grows by 10 %
# of the poses, and rewards are kept for every decision.
POSES_IN_FULL, POSE_PERIOD, POSE_WINDOW = 10_000, 10_000, 1_000


def recorded_poses(decisions: np.ndarray) -> np.ndarray:
    """Which of the (1-based) `decisions` a training recording keeps the pose of."""
    return (decisions <= POSES_IN_FULL) | ((decisions - 1) % POSE_PERIOD >= POSE_PERIOD - POSE_WINDOW)


def thinned(count: int, most: int) -> np.ndarray:
    """Indices of at most `most` of `count` items, evenly spread, the last always kept."""
    if count <= most:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, most).round().astype(np.int64))
