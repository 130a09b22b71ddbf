"""Tests of the linear learners: one-hot features reduce them to their tabular twins, one approx update is
one gradient step and repeated passes reach least squares, LSPI solves LSTD-Q exactly, and the feature
checks refuse what no learner can use.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_learners import ModelSimulator, run_on_model

from learners import (
    ApproxQAgent,
    ExplorationQAgent,
    LearnerConfigError,
    LSPIAgent,
    OptimisticModelAgent,
    QLearningAgent,
    make_agent,
    onehot_features,
)
from learners.transitions import TERMINAL


def _lake() -> gym.Env:
    return gym.make("FrozenLake-v1", is_slippery=True)


@pytest.mark.parametrize(
    ("tabular", "approx_settings"),
    [
        (QLearningAgent, {"k": 0.0, "epsilon": 0.8}),  # the lecture's ε-greedy Q-learning
        (ExplorationQAgent, {}),  # the exploration function f = Q + k / (N + 1)
    ],
)
def test_onehot_approx_is_its_tabular_twin(tabular: type, approx_settings: dict) -> None:
    env = _lake()
    twin = tabular(16, 4, seed=5, gamma=0.9)
    approx = ApproxQAgent(16, 4, onehot_features(16, 4), seed=5, gamma=0.9, **approx_settings)
    actions = [run_on_model(agent, ModelSimulator(env, seed=1), 3000) for agent in (twin, approx)]
    assert actions[0] == actions[1]
    np.testing.assert_allclose(approx.q_values(), twin.q_values(), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(approx.visit_counts(), twin.visit_counts())


def test_onehot_lspi_plans_like_rmax() -> None:
    # LSTD-Q on one-hot features is policy evaluation of the empirical model; the virtual samples make a
    # never-tried pair worth R_max / (1 - γ), R-max's value. With a tiny ridge the plans agree.
    env = _lake()
    lspi = LSPIAgent(16, 4, seed=2, gamma=0.9, ridge=1e-9, prior=1.0, k=0.0, refit_every=1, policy_rounds=50)
    rmax = OptimisticModelAgent(16, 4, seed=2, gamma=0.9)
    simulator = ModelSimulator(env, seed=3)
    run_on_model(lspi, simulator, 400)
    # Feed rmax the transitions lspi saw, through its counts: compare the plans on the same model.
    rmax._counts[:] = lspi._counts
    rmax._reward_sums[:] = lspi._reward_sums
    pairs, next_states, counts = lspi.transition_entries()  # lspi keeps no entry for a terminated transition
    ended = lspi._counts.reshape(-1) - np.bincount(pairs, weights=counts, minlength=64).astype(np.int64)
    ends = np.flatnonzero(ended)
    pairs, counts = np.concatenate([pairs, ends]), np.concatenate([counts, ended[ends]])
    next_states = np.concatenate([next_states, np.full(ends.size, TERMINAL)])
    order = np.lexsort((next_states, pairs))
    rmax._transition_pairs, rmax._transition_next_states = pairs[order], next_states[order]
    rmax._transition_counts = counts[order]
    rmax._legal_masks[:] = lspi._legal_masks
    rmax._after_load()
    rmax._replan()
    np.testing.assert_allclose(lspi.q_values(), rmax.q_values(), rtol=1e-5)


def _synthetic(seed: int, samples: int = 40, n_features: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A one-step regression task: ``samples`` states, one action, features φ and rewards r = φ·w* + noise."""
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(samples, 1, n_features))
    rewards = phi[:, 0] @ np.array([1.0, -2.0, 0.5]) + 0.1 * rng.normal(size=samples)
    return phi, rewards


def test_one_approx_update_is_one_gradient_step_and_passes_reach_least_squares() -> None:
    phi, rewards = _synthetic(0)
    samples = len(rewards)
    agent = ApproxQAgent(samples, 1, phi, seed=0, gamma=0.0, k=0.0, alpha=0.05)  # γ = 0: Q fits the reward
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


def test_lspi_solves_the_closed_form_least_squares_problem() -> None:
    phi, rewards = _synthetic(1)
    samples = len(rewards)
    agent = LSPIAgent(samples, 1, phi, seed=0, gamma=0.0, ridge=0.5, prior=0.0, refit_every=1)
    mask = np.ones(1, dtype=np.int8)
    repeats = np.random.default_rng(2).integers(1, 4, size=samples)  # some samples seen several times
    for state in range(samples):
        for _ in range(repeats[state]):
            agent.act(state, mask)
            agent.update(state, 0, float(rewards[state]), state, mask)
    design, weights = phi[:, 0], repeats.astype(float)
    ridge = np.linalg.solve(design.T @ (weights[:, None] * design) + 0.5 * np.eye(3), design.T @ (weights * rewards))
    np.testing.assert_allclose(agent.weights(), ridge, rtol=1e-10)


def test_lspi_greedy_actions_keep_to_tried_pairs() -> None:
    # One feature, φ(s, 1) = 2 φ(s, 0): after rewards for action 0 alone, the fit extrapolates a Q twice as high
    # to the untried action 1. A greedy step trusts only pairs with samples; a state with none takes the fit.
    phi = np.array([[[1.0], [2.0]], [[1.0], [2.0]]])
    agent = LSPIAgent(2, 2, phi, seed=0, gamma=0.0, ridge=1e-6, k=0.0, refit_every=1)
    mask = np.ones(2, dtype=np.int8)
    for _ in range(3):
        agent.update(0, 0, 1.0, 0, mask)
    q = agent.q_values()
    assert q[0, 1] > q[0, 0] > 0.0  # the acting fit extrapolates
    np.testing.assert_array_equal(agent.greedy_policy(np.ones((2, 2))), [0, 1])


def test_lstd_q_matches_its_fixed_point_with_discounting() -> None:
    # γ > 0: LSTD-Q's w is the fixed point of the projected Bellman equation Φw = Π(R + γ P Φ_π w).
    rng = np.random.default_rng(4)
    n_states, n_actions, n_features = 6, 2, 4
    phi = rng.normal(size=(n_states, n_actions, n_features))
    agent = LSPIAgent(n_states, n_actions, phi, seed=0, gamma=0.8, ridge=1e-8, prior=0.0, refit_every=10**6)
    masks = np.ones(n_actions, dtype=np.int8)
    for _ in range(300):
        state, action = int(rng.integers(n_states)), int(rng.integers(n_actions))
        agent.act(state, masks)
        agent.update(state, action, float(rng.normal()), int(rng.integers(n_states)), masks)
    policy = np.zeros(n_states, dtype=np.int64)
    a_matrix, b_vector = agent.lstd_system(policy)
    weights = np.linalg.solve(a_matrix, b_vector)
    # The agent solves in pair space (the push-through identity): the same weights, to the rounding of a pair
    # system of rank 4 + a 1e-8 ridge (measured: 3e-5 relative).
    np.testing.assert_allclose(agent.lstd_weights(policy), weights, rtol=2e-4)
    design = phi.reshape(-1, n_features)
    counts = agent.visit_counts().reshape(-1).astype(float)
    rewards = agent._reward_sums.reshape(-1) / np.maximum(counts, 1)
    pairs, next_states, transition_counts = agent.transition_entries()
    transitions = np.zeros((n_states * n_actions, n_states))
    np.add.at(transitions, (pairs, next_states), transition_counts)
    next_phi = transitions @ phi[np.arange(n_states), policy]
    next_phi /= np.maximum(counts, 1)[:, None]
    # Weighted projection of the Bellman backup onto the features, with the visit counts as weights.
    backup = rewards + 0.8 * next_phi @ weights
    projected = np.linalg.lstsq(np.sqrt(counts)[:, None] * design, np.sqrt(counts) * backup, rcond=None)[0]
    np.testing.assert_allclose(weights, projected, rtol=1e-5, atol=1e-8)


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
        ApproxQAgent(4, 2, features)


def test_a_named_feature_set_needs_its_matrix_and_tabular_agents_take_none() -> None:
    with pytest.raises(LearnerConfigError, match="needs its feature matrix"):
        make_agent("approx", 4, 2, feature_set="tiles")
    with pytest.raises(LearnerConfigError, match="tabular"):
        make_agent("qlearning", 4, 2, np.ones((4, 2, 1)))


@pytest.mark.parametrize("name", ["approx", "lspi"])
def test_checkpoint_keeps_the_features(name: str) -> None:
    phi = np.random.default_rng(0).random((16, 4, 5)) + 0.1
    agent = make_agent(name, 16, 4, phi, seed=1, feature_set="custom")
    run_on_model(agent, ModelSimulator(_lake(), seed=0), 200)
    rebuilt = type(agent).from_state_dict(agent.state_dict())
    np.testing.assert_array_equal(rebuilt._features, phi)
    np.testing.assert_array_equal(rebuilt.q_values(), agent.q_values())
    assert rebuilt.hyperparameters() == agent.hyperparameters()
