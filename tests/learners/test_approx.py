"""Approximate Q-learning (`learners/approx.py`): its tabular twin and its update as a gradient step."""

from __future__ import annotations

import numpy as np
import pytest
from learner_worlds import (
    ModelSimulator,
    lake,
    run_on_model,
    synthetic_regression,
)

from learners import (
    Approx,
    Explore,
    QLearning,
    onehot_features,
)


@pytest.mark.parametrize(
    ("tabular", "approx_settings"),
    [
        (QLearning, {"k": 0.0, "epsilon": 0.8}),  # the lecture's ε-greedy Q-learning
        (Explore, {}),  # the exploration function f = Q + k / (N + 1)
    ],
)
def test_onehot_approx_is_its_tabular_twin(tabular: type, approx_settings: dict) -> None:
    env = lake()
    twin = tabular(16, 4, seed=5, gamma=0.9)
    approx = Approx(16, 4, onehot_features(16, 4), seed=5, gamma=0.9, **approx_settings)
    actions = [run_on_model(agent, ModelSimulator(env, seed=1), 3000) for agent in (twin, approx)]
    assert actions[0] == actions[1]
    np.testing.assert_allclose(approx.q_values(), twin.q_values(), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(approx.visit_counts(), twin.visit_counts())


def test_one_approx_update_is_one_gradient_step_and_passes_reach_least_squares() -> None:
    phi, rewards = synthetic_regression(0)
    samples = len(rewards)
    agent = Approx(samples, 1, phi, seed=0, gamma=0.0, k=0.0, alpha=0.05)  # γ = 0: Q fits the reward
    mask = np.ones(1, dtype=np.int8)
    agent._weights[:] = [0.3, 0.1, -0.2]
    before = agent.weights().copy()
    agent.act(0, mask)
    agent.update(0, 0, float(rewards[0]), 1, mask)
    features = phi[0, 0]
    gradient = -(rewards[0] - features @ before) * features  # ∂/∂w of (r - φ·w)² / 2
    np.testing.assert_allclose(agent.weights(), before - 0.05 / (features @ features) * gradient, rtol=1e-14)
    for _ in range(400):  # passes over the data with a small step approach the least-squares solution
        for state in range(samples):
            agent.act(state, mask)
            agent.update(state, 0, float(rewards[state]), state, mask)
    least_squares = np.linalg.lstsq(phi[:, 0], rewards, rcond=None)[0]
    np.testing.assert_allclose(agent.weights(), least_squares, atol=0.02)
