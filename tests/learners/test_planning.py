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


# ----- hand-made models whose answers are worked out by hand ---------------------------------------------


def test_a_prize_state_is_worth_its_reward_forever_and_the_way_there_one_discount_less() -> None:
    # State 0: stay (0) or go to 1 (0); state 1: stay and earn 1 (forever), or go back to 0 (0).
    rewards = np.array([[0.0, 0.0], [1.0, 0.0]])
    next_states = np.array([[0, 1], [1, 0]])
    legal = np.ones((2, 2), dtype=bool)
    q, values, policy = policy_iteration(rewards, next_states, legal, 0.9, np.zeros(2, dtype=np.int64))
    np.testing.assert_allclose(values, [9.0, 10.0])  # V1 = 1 / (1 - 0.9), V0 = 0.9 V1
    assert policy.tolist() == [1, 0]
    np.testing.assert_allclose(q, [[8.1, 9.0], [10.0, 8.1]])


@pytest.mark.parametrize(("gamma", "best_first_action"), [(0.9, 1), (0.5, 0)])
def test_the_discount_decides_between_a_one_off_prize_and_a_loop(gamma: float, best_first_action: int) -> None:
    # From 0: take 5 once and sit in 2 (worth 0 forever), or loop 0 -> 1 -> 0 earning 1 a step.
    rewards = np.array([[5.0, 1.0], [1.0, 1.0], [0.0, 0.0]])
    next_states = np.array([[2, 1], [0, 0], [2, 2]])
    legal = np.ones((3, 2), dtype=bool)
    _, values, policy = policy_iteration(rewards, next_states, legal, gamma, np.zeros(3, dtype=np.int64))
    loop = 1.0 / (1.0 - gamma)  # 10 at 0.9, 2 at 0.5: the prize (5) wins only at the short horizon
    assert policy[0] == best_first_action
    assert values[0] == pytest.approx(max(5.0, loop))


def test_an_illegal_warm_start_is_replaced_by_a_legal_action() -> None:
    rewards = np.array([[1.0, 3.0]])
    next_states = np.array([[0, 0]])
    legal = np.array([[True, False]])  # the better move is not allowed
    _, values, policy = policy_iteration(rewards, next_states, legal, 0.5, np.array([1]))
    assert policy.tolist() == [0] and values[0] == pytest.approx(2.0)


@pytest.mark.parametrize("dense_limit", [1024, 0], ids=["dense", "iterative"])
def test_a_coin_flip_chain_has_its_closed_form_values(dense_limit: int, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(planning, "MAX_DENSE_STATES", dense_limit)
    # State 0 earns 1 and stays or moves on to 1 with probability 1/2 each; state 1 earns 2 and ends the
    # episode (no outcome); state 2 earns nothing and moves to 0 for sure.
    gamma = 0.9
    values = planning.sparse_policy_values(
        np.array([1.0, 2.0, 0.0]),
        np.array([0, 0, 2]),
        np.array([0, 1, 0]),
        np.array([0.5, 0.5, 1.0]),
        gamma,
        doubling_rounds(gamma),
    )
    v0 = (1.0 + gamma * 0.5 * 2.0) / (1.0 - gamma * 0.5)  # V0 = 1 + γ (V0 / 2 + V1 / 2), V1 = 2
    np.testing.assert_allclose(values, [v0, 2.0, gamma * v0], rtol=1e-10)


def test_sparse_policy_iteration_takes_the_safe_move_when_the_risky_one_often_ends_the_episode() -> None:
    # One state, two moves: a safe one (reward 1, stays) and a risky one (reward 3, stays with probability 0.2,
    # else the episode ends). Safe: 1 / (1 - γ) = 10; risky: 3 / (1 - 0.2 γ) = 3.66 at γ = 0.9.
    rewards = np.array([[1.0, 3.0]])
    q, values, policy = sparse_policy_iteration(
        rewards,
        np.array([0, 1]),
        np.array([0, 0]),
        np.array([1.0, 0.2]),
        np.ones((1, 2), dtype=bool),
        0.9,
        np.array([1]),
    )
    assert policy.tolist() == [0]
    np.testing.assert_allclose(q, [[10.0, 3.0 + 0.9 * 0.2 * 10.0]])
    assert values[0] == pytest.approx(10.0)


def test_doubling_rounds_cover_the_horizon_and_row_max_is_the_rows_maximum() -> None:
    assert doubling_rounds(0.0) == 0
    for gamma in (0.5, 0.9, 0.99, 0.999):
        rounds = doubling_rounds(gamma)
        assert gamma ** (2**rounds) < 1e-17 <= gamma ** (2 ** (rounds - 1)) or rounds == 1
    values = np.array([[1.0, -np.inf, 3.0], [-2.0, -1.0, -np.inf]])
    np.testing.assert_array_equal(planning.row_max(values), [3.0, -1.0])
