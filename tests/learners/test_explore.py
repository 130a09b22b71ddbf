"""The exploration-function agent (`learners/explore.py`): its default bonus scale."""

from __future__ import annotations

import pytest

from learners import (
    Explore,
)


def test_default_k_is_on_the_q_value_scale() -> None:
    # A quarter of the largest possible Q-value, reward_bound / (1 - gamma) = 50.
    assert Explore(2, 2, reward_bound=5.0, gamma=0.9).settings.k == pytest.approx(12.5)
    assert Explore(2, 2, k=3.0).hyperparameters()["k"] == 3.0
