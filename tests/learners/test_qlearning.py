"""Tabular Q-learning (`learners/qlearning.py`): convergence to Q* under the step-size schedules."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from learner_worlds import (
    model_tables,
    train_on_gym,
    value_iteration,
)

from learners import (
    QLearning,
)

# 1/N is the sample mean, yet it converges notoriously slowly when gamma is near 1 (measured at gamma = 0.9:
# max error 0.31-0.34 after 30k steps, 0.10-0.12 after 300k, 3 seeds). Hence gamma = 0.5 for it here.
# Measured max |Q - Q*| over 10 seeds: inverse_count 0.032 (median 0.019); polynomial 0.0037 (median
# 0.0005); constant 3e-16 (a constant step is exact on a deterministic task).
Q_STAR_CASES = [
    ("inverse_count", 0.5, 30_000, 0.06),
    ("polynomial", 0.9, 100_000, 0.02),
    ("constant", 0.9, 30_000, 1e-9),
]


@pytest.mark.parametrize(
    ("alpha_schedule", "gamma", "steps", "tolerance"), Q_STAR_CASES, ids=[case[0] for case in Q_STAR_CASES]
)
def test_q_learning_converges_to_q_star(alpha_schedule: str, gamma: float, steps: int, tolerance: float) -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    transitions, rewards = model_tables(env)
    q_star = value_iteration(transitions, rewards, gamma)
    agent = QLearning(16, 4, seed=0, alpha_schedule=alpha_schedule, gamma=gamma)

    train_on_gym(agent, env, steps, seed=0)

    visited = agent.visit_counts() > 0
    # Every pair of every non-terminal state reachable from the start is visited (terminal states
    # are only entered by done transitions, so the search below never adds them).
    reachable = {0}
    frontier = [0]
    while frontier:
        state = frontier.pop()
        for action in range(4):
            for _, next_state, _, done in env.unwrapped.P[state][action]:
                if not done and next_state not in reachable:
                    reachable.add(next_state)
                    frontier.append(next_state)
    for state in reachable:
        assert visited[state].all(), f"state {state} not fully explored"
    error = np.abs(agent.q_values() - q_star)[visited].max()
    assert error < tolerance, f"max |Q - Q*| over visited pairs = {error:.4f}"
