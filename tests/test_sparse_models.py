"""Sparse models: rmax and lspi keep N(s,a,s') as the entries seen and plan without S x S matrices, so they run
on grids whose dense model would not fit (65 x 97 buckets); the sparse planner agrees with a dense solve, and a
checkpoint's sparse counts are checked on load.
"""

from __future__ import annotations

import tracemalloc

import gymnasium as gym
import numpy as np
import pytest
from test_learners import ModelSimulator, run_on_model, through_files

from learners import LearnerConfigError, LSPIAgent, OptimisticModelAgent, planning
from learners.planning import policy_iteration, sparse_policy_iteration
from learners.transitions import TERMINAL


def grid_task(arms: int, hands: int) -> tuple[np.ndarray, np.ndarray]:
    """The crawler's bucket graph without physics: (S, 4) next states (arm up/down, hand up/down) and masks."""
    arm, hand = np.divmod(np.arange(arms * hands), hands)
    moves = [(arm + 1, hand), (arm - 1, hand), (arm, hand + 1), (arm, hand - 1)]
    next_states = np.stack([np.clip(a, 0, arms - 1) * hands + np.clip(h, 0, hands - 1) for a, h in moves], axis=1)
    masks = np.stack([(a >= 0) & (a < arms) & (h >= 0) & (h < hands) for a, h in moves], axis=1).astype(np.int8)
    return next_states, masks


def drive(agent: OptimisticModelAgent | LSPIAgent, task: tuple[np.ndarray, np.ndarray], steps: int, seed: int) -> None:
    next_states, masks = task
    rewards = np.random.default_rng(seed).uniform(-0.5, 1.0, size=next_states.shape)
    state = next_states.shape[0] // 2
    for _ in range(steps):
        action = agent.act(state, masks[state])
        following = int(next_states[state, action])
        agent.update(state, action, float(rewards[state, action]), following, masks[following])
        state = following


def test_rmax_builds_and_learns_on_a_65_by_97_grid_in_little_memory() -> None:
    task = grid_task(65, 97)  # 6,305 states: a dense (S, A, S + 1) int64 count table alone would be 1.3 GB
    tracemalloc.start()
    agent = OptimisticModelAgent(6305, 4, seed=0, reward_bound=1.0)
    drive(agent, task, 300, seed=1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 8 * 2**20, f"peak {peak / 2**20:.1f} MiB"  # measured: 2.8 MiB
    pairs, _, counts = agent.transition_entries()
    tried = np.flatnonzero(agent.visit_counts().reshape(-1))
    np.testing.assert_array_equal(pairs, tried)  # a deterministic task: one entry per pair tried
    assert counts.sum() == 300 and agent.exploration_level() > 0.9
    policy = agent.greedy_policy(task[1])
    assert (task[1][np.arange(6305), policy] == 1).all()
    restored = OptimisticModelAgent(6305, 4, seed=5, reward_bound=1.0)
    restored.load_state_dict(through_files(agent.state_dict()))
    drive(agent, task, 50, seed=1)
    drive(restored, task, 50, seed=1)
    np.testing.assert_array_equal(restored.q_values(), agent.q_values())


def test_lspi_builds_and_learns_on_a_33_by_49_grid_in_feature_space() -> None:
    # More pairs (6,468) than features (64): solved in feature space, with no pair kernel (335 MB dense), from
    # the features' nonzero entries (a bias and about 10 % of the rest, as tiles are sparse).
    task = grid_task(33, 49)
    rng = np.random.default_rng(2)
    features = rng.normal(size=(1617, 4, 64)) * (rng.random((1617, 4, 64)) < 0.1)
    features[:, :, 0] = 1.0
    tracemalloc.start()
    agent = LSPIAgent(1617, 4, features, seed=0, feature_set="random", refit_every=20)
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
    agent = LSPIAgent(4, 2, rng.normal(size=(4, 2, 12)), seed=0, feature_set="random", gamma=0.9, ridge=1e-3)
    masks = np.ones(2, dtype=np.int8)
    for _ in range(100):
        state, action = int(rng.integers(4)), int(rng.integers(2))
        agent.act(state, masks)
        agent.update(state, action, float(rng.normal()), int(rng.integers(4)), masks, terminated=rng.random() < 0.1)
    assert agent._kernel is not None
    policy = np.array([0, 1, 1, 0])
    np.testing.assert_allclose(agent.lstd_weights(policy), np.linalg.solve(*agent.lstd_system(policy)), rtol=1e-6)


def random_model(seed: int, n_states: int, n_actions: int, stochastic: float) -> tuple[np.ndarray, ...]:
    """A random sparse model: each pair has one next state, or (with probability ``stochastic``) two or three,
    and sometimes a chance of ending; returns rewards, outcome pairs, next states, probabilities, legal."""
    rng = np.random.default_rng(seed)
    rewards = rng.normal(size=(n_states, n_actions))
    pairs, next_states, probabilities = [], [], []
    for pair in range(n_states * n_actions):
        count = int(rng.integers(2, 4)) if rng.random() < stochastic else 1
        weights = rng.dirichlet(np.ones(count)) * (rng.uniform(0.7, 1.0) if rng.random() < 0.2 else 1.0)
        pairs += [pair] * count
        next_states += sorted(rng.choice(n_states, size=count, replace=False).tolist())
        probabilities += weights.tolist()
    legal = rng.random((n_states, n_actions)) < 0.8
    legal[np.arange(n_states), rng.integers(n_actions, size=n_states)] = True
    return rewards, np.array(pairs), np.array(next_states), np.array(probabilities), legal


def dense_optimum(model: tuple[np.ndarray, ...], gamma: float) -> np.ndarray:
    """Q* by value iteration on the dense model, to 1e-13."""
    rewards, pairs, next_states, probabilities, legal = model
    n_states, n_actions = rewards.shape
    transitions = np.zeros((n_states * n_actions, n_states))
    np.add.at(transitions, (pairs, next_states), probabilities)
    values = np.zeros(n_states)
    while True:
        q = rewards + gamma * (transitions @ values).reshape(n_states, n_actions)
        updated = np.where(legal, q, -np.inf).max(axis=1)
        if np.abs(updated - values).max() < 1e-13:
            return q
        values = updated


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


@pytest.mark.parametrize("slippery", [False, True])
def test_rmax_plan_is_the_optimum_of_its_model(slippery: bool) -> None:
    # Deterministic lake: the pointer-doubling path; slippery: several next states per pair, the sparse path.
    env = gym.make("FrozenLake-v1", is_slippery=slippery)
    agent = OptimisticModelAgent(16, 4, seed=0, gamma=0.95, known_visits=3)
    run_on_model(agent, ModelSimulator(env, seed=0), 300)
    agent._replan()
    known = agent.visit_counts() >= 3
    pairs, next_states, counts = agent.transition_entries()
    kept = known.reshape(-1)[pairs] & (next_states != TERMINAL)
    # Unknown pairs as rmax values them: a reward worth the bound forever, and no next state.
    rewards = np.where(known, agent._r_hat, agent.optimistic_value)
    probabilities = counts[kept] / agent.visit_counts().reshape(-1)[pairs[kept]]
    model = (rewards, pairs[kept], next_states[kept], probabilities, agent._legal_masks != 0)
    np.testing.assert_allclose(agent.q_values(), dense_optimum(model, 0.95), rtol=1e-9)
    assert (np.count_nonzero(known.reshape(-1)[pairs]) > known.sum()) == slippery  # several next states


@pytest.mark.parametrize("agent_class", [OptimisticModelAgent, LSPIAgent])
def test_sparse_counts_are_checked_on_load(agent_class: type) -> None:
    agent = agent_class(16, 4, seed=0)
    run_on_model(agent, ModelSimulator(gym.make("FrozenLake-v1", is_slippery=True), seed=0), 200)
    saved = agent.state_dict()
    arrays = saved["arrays"]
    pairs, next_states, counts = (
        arrays[key] for key in ("transition_pairs", "transition_next_states", "transition_counts")
    )

    def tampered(**changes: np.ndarray) -> dict:
        return {**saved, "arrays": {**arrays, **changes}}

    cases = [
        (tampered(transition_pairs=pairs[:-1]), "one length"),
        (tampered(transition_pairs=pairs[::-1].copy(), transition_next_states=next_states[::-1].copy()), "sorted"),
        (tampered(transition_next_states=np.full_like(next_states, 16)), "next states"),
        (tampered(transition_pairs=np.full_like(pairs, 64)), "pairs"),
        (tampered(transition_counts=counts + 1), "add up"),
        (tampered(transition_counts=np.zeros_like(counts)), ">= 1"),
        (tampered(transition_counts=counts.astype(np.float64)), "integers"),
        (tampered(transition_counts=counts[:, None]), "1-D"),
    ]
    for state, message in cases:
        with pytest.raises(LearnerConfigError, match=message):
            agent_class(16, 4, seed=0).load_state_dict(state)
    longer = agent_class(16, 4, seed=0)  # a checkpoint with more entries than the fresh agent loads
    longer.load_state_dict(saved)
    np.testing.assert_array_equal(longer.transition_entries()[0], pairs)
