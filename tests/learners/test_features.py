"""Feature matrices (`learners/features.py`): bad ones are refused with a message that says why."""

from __future__ import annotations

import numpy as np
import pytest

from learners import (
    Approx,
    LearnerConfigError,
)


@pytest.mark.parametrize(
    ("features", "message"),
    [
        (np.zeros((4, 2, 3)), "nonzero feature"),
        (np.ones((4, 2)), "shape"),
        (np.full((4, 2, 3), np.nan), "finite"),
        (np.ones((5, 2, 3)), "shape"),
        (np.array([["a"]]), "numeric"),
    ],
)
def test_bad_feature_matrices_are_refused(features: np.ndarray, message: str) -> None:
    with pytest.raises(LearnerConfigError, match=message):
        Approx(4, 2, features)
