"""What a checkpoint's tables may hold, checked before an agent loads them: the shape and dtype of the table each
replaces, and values in range (counts, masks, policies, state records, values).
"""

from __future__ import annotations

import numpy as np

from learners.settings import LearnerConfigError

# What a loaded table may hold: values up to VALUE_LIMIT / (1 - gamma) (< 1e28) with room to spare, and
# counts far below int64 overflow.
MAX_TABLE_VALUE = 1e30
MAX_COUNT = 2**62


def checked_table(
    key: str, value: object, current: np.ndarray, variable_length: bool, n_states: int, n_actions: int
) -> np.ndarray:
    """A checkpoint's table ``key`` as a copy in the dtype of ``current``, the table it replaces, or
    LearnerConfigError; ``variable_length`` tables (sparse ones) may differ from it in length (first axis)."""
    array = np.asarray(value)
    if variable_length:
        if array.shape[1:] != current.shape[1:] or array.ndim != current.ndim:
            expected = ("n", *current.shape[1:])
            raise LearnerConfigError(f"checkpoint array {key!r} has shape {array.shape}, expected {expected}")
    elif array.shape != current.shape:
        raise LearnerConfigError(f"checkpoint array {key!r} has shape {array.shape}, expected {current.shape}")
    if not np.can_cast(array.dtype, current.dtype, casting="same_kind"):
        raise LearnerConfigError(f"checkpoint array {key!r} has dtype {array.dtype}, expected {current.dtype}")
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        raise LearnerConfigError(f"checkpoint array {key!r} holds NaN or inf")
    check_table_values(key, array, n_states, n_actions)
    return array.astype(current.dtype, copy=True)


def check_table_values(key: str, array: np.ndarray, n_states: int, n_actions: int) -> None:
    """Values a table can hold, by its name: counts non-negative and far from int64 overflow, masks 0/1 with a
    legal action per state, policies valid actions, state records valid states or -1, values within
    `MAX_TABLE_VALUE`."""
    if array.size == 0:
        return
    if key.endswith("policy"):
        if array.min() < 0 or array.max() >= n_actions:
            raise LearnerConfigError(f"checkpoint array {key!r} holds actions outside [0, {n_actions})")
    elif key in ("legal_masks", "seen_states"):
        if not np.isin(array, (0, 1)).all():
            raise LearnerConfigError(f"checkpoint array {key!r} must hold only 0 and 1")
        if key == "legal_masks" and not array.any(axis=-1).all():
            raise LearnerConfigError("checkpoint array 'legal_masks' has a state with no legal action")
    elif key.endswith("states"):  # a record of states visited, -1 where there is none yet
        if array.min() < -1 or array.max() >= n_states:
            raise LearnerConfigError(f"checkpoint array {key!r} holds states outside [-1, {n_states})")
    elif array.dtype.kind in "iu":
        if array.min() < 0 or array.max() > MAX_COUNT:
            raise LearnerConfigError(f"checkpoint array {key!r} holds counts outside [0, {MAX_COUNT:.0e}]")
    elif array.dtype.kind == "f" and np.abs(array).max() > MAX_TABLE_VALUE:
        raise LearnerConfigError(f"checkpoint array {key!r} holds values beyond ±{MAX_TABLE_VALUE:g}")
