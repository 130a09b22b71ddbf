"""Least-squares policy iteration (`learners/lspi.py`): the closed-form solves, the greedy policy, grids solved in
feature space.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
from learner_worlds import (
    ModelSimulator,
    drive,
    grid_task,
    lake,
    run_on_model,
    synthetic_regression,
)

from learners import (
    LSPI,
    RMax,
)
from learners.transitions import TERMINAL


def test_onehot_lspi_plans_like_rmax() -> None:
    # LSTD-Q on one-hot features is policy evaluation of the empirical model; the virtual samples make a
    # never-tried pair worth R_max / (1 - γ), R-max's value. With a tiny ridge the plans agree.
    env = lake()
    lspi = LSPI(16, 4, seed=2, gamma=0.9, ridge=1e-9, prior=1.0, k=0.0, refit_every=1, policy_rounds=50)
    rmax = RMax(16, 4, seed=2, gamma=0.9)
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


def test_lspi_solves_the_closed_form_least_squares_problem() -> None:
    phi, rewards = synthetic_regression(1)
    samples = len(rewards)
    agent = LSPI(samples, 1, phi, seed=0, gamma=0.0, ridge=0.5, prior=0.0, refit_every=1)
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
    agent = LSPI(2, 2, phi, seed=0, gamma=0.0, ridge=1e-6, k=0.0, refit_every=1)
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
    agent = LSPI(n_states, n_actions, phi, seed=0, gamma=0.8, ridge=1e-8, prior=0.0, refit_every=10**6)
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


def test_lspi_builds_and_learns_on_a_33_by_49_grid_in_feature_space() -> None:
    # More pairs (6,468) than features (64): solved in feature space, with no pair kernel (335 MB dense), from
    # the features' nonzero entries (a bias and about 10 % of the rest, as tiles are sparse).
    task = grid_task(33, 49)
    rng = np.random.default_rng(2)
    features = rng.normal(size=(1617, 4, 64)) * (rng.random((1617, 4, 64)) < 0.1)
    features[:, :, 0] = 1.0
    tracemalloc.start()
    agent = LSPI(1617, 4, features, seed=0, feature_set="random", refit_every=20)
    drive(agent, task, 200, seed=3)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert agent._kernel is None and not agent._dense_rows
    assert peak < 32 * 2**20, f"peak {peak / 2**20:.1f} MiB"  # measured: 6.9 MiB, the features' tables 3 x 3.3 MB
    assert np.isfinite(agent.weights()).all() and np.abs(agent.weights()).max() > 0.0
    policy = agent.greedy_policy(task[1])
    np.testing.assert_allclose(agent.lstd_weights(policy), np.linalg.solve(*agent.lstd_system(policy)))
    # The system built from the nonzero entries is the dense formula's: Φᵀ (N φ - γ N' φ_π) + ridge · I.
    flat = features.reshape(-1, 64)
    pairs, next_states, counts = agent.transition_entries()
    next_phi = np.zeros_like(flat)
    np.add.at(next_phi, pairs, counts[:, None] * features[next_states, policy[next_states]])
    weight = agent.visit_counts().reshape(-1)[:, None]
    expected = flat.T @ (weight * flat - 0.95 * next_phi) + 1e-3 * np.eye(64)
    np.testing.assert_allclose(agent.lstd_system(policy)[0], expected, rtol=1e-10, atol=1e-10)


def test_lspi_pair_space_and_feature_space_solves_agree() -> None:
    # With more features (12) than pairs (8), lstd_weights solves in pair space through the kernel.
    rng = np.random.default_rng(4)
    agent = LSPI(4, 2, rng.normal(size=(4, 2, 12)), seed=0, feature_set="random", gamma=0.9, ridge=1e-3)
    masks = np.ones(2, dtype=np.int8)
    for _ in range(100):
        state, action = int(rng.integers(4)), int(rng.integers(2))
        agent.act(state, masks)
        agent.update(state, action, float(rng.normal()), int(rng.integers(4)), masks, terminated=rng.random() < 0.1)
    assert agent._kernel is not None
    policy = np.array([0, 1, 1, 0])
    np.testing.assert_allclose(agent.lstd_weights(policy), np.linalg.solve(*agent.lstd_system(policy)), rtol=1e-6)
