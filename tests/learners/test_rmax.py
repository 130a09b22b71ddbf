"""The optimistic model-based agent (`learners/rmax.py`): big grids in little memory, plans that are the optimum of the
model.
"""

from __future__ import annotations

import tracemalloc

import gymnasium as gym
import numpy as np
import pytest
from learner_worlds import (
    ModelSimulator,
    dense_optimum,
    drive,
    grid_task,
    run_on_model,
    through_files,
)

from learners import RMax
from learners.transitions import TERMINAL


def test_rmax_builds_and_learns_on_a_65_by_97_grid_in_little_memory() -> None:
    task = grid_task(65, 97)  # 6,305 states: a dense (S, A, S + 1) int64 count table alone would be 1.3 GB
    tracemalloc.start()
    agent = RMax(6305, 4, seed=0, reward_bound=1.0)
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
    restored = RMax(6305, 4, seed=5, reward_bound=1.0)
    restored.load_state_dict(through_files(agent.state_dict()))
    drive(agent, task, 50, seed=1)
    drive(restored, task, 50, seed=1)
    np.testing.assert_array_equal(restored.q_values(), agent.q_values())


@pytest.mark.parametrize("slippery", [False, True])
def test_rmax_plan_is_the_optimum_of_its_model(slippery: bool) -> None:
    # Deterministic lake: the pointer-doubling path; slippery: several next states per pair, the sparse path.
    env = gym.make("FrozenLake-v1", is_slippery=slippery)
    agent = RMax(16, 4, seed=0, gamma=0.95, known_visits=3)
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
