"""The planners (`learners/planning.py`): pointer doubling, policy iteration, sparse policy iteration, on models with
known optima.
"""

from __future__ import annotations

import numpy as np
import pytest
from learner_worlds import (
    dense_optimum,
    random_model,
)

from learners import planning
from learners.planning import doubling_rounds, policy_iteration, policy_values, sparse_policy_iteration


def _random_model(rng: np.random.Generator, n_states: int, n_actions: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.normal(size=(n_states, n_actions)), rng.integers(0, n_states, size=(n_states, n_actions))


@pytest.mark.parametrize("gamma", [0.0, 0.5, 0.9, 0.99])
def test_pointer_doubling_sums_the_discounted_rewards_along_the_graph(gamma: float) -> None:
    rng = np.random.default_rng(0)
    successors = rng.integers(0, 30, size=30)
    rewards = rng.normal(size=30)
    values = policy_values(successors, rewards, gamma, doubling_rounds(gamma))
    # Brute force: follow each state's path for as long as the discount leaves anything.
    expected = np.zeros(30)
    state, factor = np.arange(30), 1.0
    for _ in range(5000):
        expected += factor * rewards[state]
        state, factor = successors[state], factor * gamma
    np.testing.assert_allclose(values, expected, rtol=1e-12, atol=1e-12)


def test_policy_iteration_finds_the_value_iteration_optimum() -> None:
    rng = np.random.default_rng(1)
    rewards, next_states = _random_model(rng, 40, 4)
    legal = rng.random((40, 4)) < 0.8
    legal[np.arange(40), rng.integers(0, 4, 40)] = True
    gamma = 0.95
    q, values, policy = policy_iteration(rewards, next_states, legal, gamma, np.zeros(40, dtype=np.int64))
    v = np.zeros(40)
    for _ in range(2000):
        v = np.where(legal, rewards + gamma * v[next_states], -np.inf).max(axis=1)
    np.testing.assert_allclose(values, v, rtol=1e-9, atol=1e-9)
    assert legal[np.arange(40), policy].all()
    np.testing.assert_allclose(q[np.arange(40), policy], values)


@pytest.mark.parametrize("stochastic", [0.0, 0.1, 1.0])
@pytest.mark.parametrize("dense_limit", [1024, 3], ids=["dense", "iterative"])
def test_sparse_policy_iteration_finds_the_optimum(
    stochastic: float, dense_limit: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(planning, "MAX_DENSE_STATES", dense_limit)  # 3: the reduced system is solved iteratively
    for seed in range(3):
        model = random_model(seed, 40, 3, stochastic)
        rewards, pairs, next_states, probabilities, legal = model
        q, values, policy = sparse_policy_iteration(
            rewards, pairs, next_states, probabilities, legal, 0.95, np.zeros(40, dtype=np.int64)
        )
        optimum = dense_optimum(model, 0.95)
        np.testing.assert_allclose(q, optimum, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(values, np.where(legal, optimum, -np.inf).max(axis=1), rtol=1e-9, atol=1e-9)
        assert (legal[np.arange(40), policy]).all()


def test_sparse_and_deterministic_planners_agree() -> None:
    rewards, pairs, next_states, _, legal = random_model(7, 60, 4, 0.0)
    successors = next_states.reshape(60, 4)
    start = np.zeros(60, dtype=np.int64)
    deterministic = policy_iteration(rewards, successors, legal, 0.99, start)
    sparse = sparse_policy_iteration(rewards, pairs, next_states, np.ones(pairs.size), legal, 0.99, start)
    for one, other in zip(deterministic, sparse, strict=True):
        np.testing.assert_allclose(one, other, rtol=1e-12)
