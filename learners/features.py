"""Feature matrices φ(s, a) for the linear learners, and their checks. A task gives its learners one
(n_states, n_actions, n_features) float array; `onehot` is the task-free one that makes a linear learner
its tabular twin. Task-specific features (the crawler's tiles and kinematics) live with the task.
"""

from __future__ import annotations

import numpy as np

from learners.base import LearnerConfigError

# A dense feature matrix above this many entries (8 bytes each, ~160 MB) is refused.
MAX_FEATURE_ENTRIES = 20_000_000
# Feature values beyond this are refused: a normalised feature is of order 1, and the squared norms the
# updates divide by must stay far from overflow.
MAX_FEATURE_VALUE = 1e6


def onehot_features(n_states: int, n_actions: int) -> np.ndarray:
    """One feature per (state, action): φ(s, a) = e_{s·n_actions + a}, so that Q = φ·w is a table."""
    entries = n_states * n_actions * n_states * n_actions
    if entries > MAX_FEATURE_ENTRIES:
        raise LearnerConfigError(
            f"one-hot features for {n_states} states x {n_actions} actions need {entries:,} entries, more than "
            f"{MAX_FEATURE_ENTRIES:,}; use fewer states or compact features"
        )
    return np.eye(n_states * n_actions).reshape(n_states, n_actions, n_states * n_actions)


def check_features(features: object, n_states: int, n_actions: int) -> np.ndarray:
    """``features`` as a C-contiguous float64 (n_states, n_actions, n_features) array, or LearnerConfigError.

    Every value is finite and within ±MAX_FEATURE_VALUE, and every (state, action) has a nonzero feature
    (else nothing could be learnt about it, and its normalised step would divide by zero).
    """
    array = np.asarray(features)
    if array.dtype.kind not in "fiub":
        raise LearnerConfigError(f"features must be a numeric array, got dtype {array.dtype}")
    if array.ndim != 3 or array.shape[:2] != (n_states, n_actions) or array.shape[2] < 1:
        raise LearnerConfigError(
            f"features must have shape ({n_states}, {n_actions}, n_features >= 1), got {array.shape}"
        )
    if array.size > MAX_FEATURE_ENTRIES:
        raise LearnerConfigError(f"features have {array.size:,} entries, more than {MAX_FEATURE_ENTRIES:,}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.isfinite(array).all() or np.abs(array).max() > MAX_FEATURE_VALUE:
        raise LearnerConfigError(f"features must be finite and within ±{MAX_FEATURE_VALUE:g}")
    if not (array != 0).any(axis=2).all():
        raise LearnerConfigError("every (state, action) needs a nonzero feature")
    return array
