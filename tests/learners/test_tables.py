"""What a checkpoint's tables may hold (`learners/tables.py`): shapes, dtypes and values checked, by table name."""

from __future__ import annotations

import numpy as np
import pytest

from learners import LearnerConfigError
from learners.tables import MAX_COUNT, checked_table


def checked(key: str, value: object, current: np.ndarray, variable_length: bool = False) -> np.ndarray:
    return checked_table(key, value, current, variable_length, n_states=3, n_actions=2)


def test_a_good_table_comes_back_as_a_copy_in_the_dtype_it_replaces() -> None:
    current = np.zeros((3, 2), dtype=np.float64)
    given = np.array([[1, 2], [3, 4], [5, 6]], dtype=np.int32)
    table = checked("q", given, current)
    assert table.dtype == np.float64 and table.tolist() == given.tolist() and not np.shares_memory(table, given)
    # A sparse table may have any length, but its other axes must match.
    assert checked("transition_counts", np.ones(7, dtype=np.int64), np.zeros(0, dtype=np.int64), True).size == 7


@pytest.mark.parametrize(
    ("key", "value", "current", "message"),
    [
        ("q", np.zeros((2, 2)), np.zeros((3, 2)), "shape"),
        ("q", np.zeros((3, 2)).astype(complex), np.zeros((3, 2)), "dtype"),
        ("q", np.full((3, 2), np.nan), np.zeros((3, 2)), "NaN"),
        ("q", np.full((3, 2), 1e31), np.zeros((3, 2)), "beyond"),
        ("counts", np.full((3, 2), -1), np.zeros((3, 2), dtype=np.int64), "counts outside"),
        ("counts", np.full((3, 2), MAX_COUNT + 1), np.zeros((3, 2), dtype=np.int64), "counts outside"),
        ("policy", np.array([0, 2, 1]), np.zeros(3, dtype=np.int64), "actions outside"),
        ("legal_masks", np.full((3, 2), 2, dtype=np.int8), np.ones((3, 2), dtype=np.int8), "only 0 and 1"),
        ("legal_masks", np.array([[1, 0], [0, 0], [1, 1]], dtype=np.int8), np.ones((3, 2), np.int8), "no legal"),
        ("best_states", np.array([-2, 0, 1]), np.zeros(3, dtype=np.int64), "states outside"),
        ("next_states", np.array([[0, 3], [0, 0], [0, 0]]), np.zeros((3, 2), dtype=np.int64), "states outside"),
    ],
)
def test_a_bad_table_is_refused_with_what_is_wrong(
    key: str, value: np.ndarray, current: np.ndarray, message: str
) -> None:
    with pytest.raises(LearnerConfigError, match=message):
        checked(key, value, current)
