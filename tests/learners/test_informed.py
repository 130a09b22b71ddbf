"""The protocol's floor (`learners/informed.py`): an agent told every pair's mean reward exploits the best gait they
describe from its first decision, and plans on its own sample means once it has tried a pair."""

from __future__ import annotations

import numpy as np

from learners import Informed, make_agent


def _ring(n_states: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A ring: action 0 forward (reward 1), 1 back (-1), 2 stay (0.2); the told means as the first feature."""
    moves = np.stack(
        [(np.arange(n_states) + 1) % n_states, (np.arange(n_states) - 1) % n_states, np.arange(n_states)], 1
    )
    means = np.tile([1.0, -1.0, 0.2], (n_states, 1))
    return moves, np.stack([means, np.ones_like(means)], axis=2)


def test_told_means_give_the_best_gait_before_any_decision_and_samples_override_them() -> None:
    moves, told = _ring()
    agent = Informed(12, 3, told, moves, seed=0, feature_set="true_reward")
    masks = np.ones((12, 3), dtype=np.int8)
    assert (agent.greedy_policy(masks) == 0).all()
    assert agent.act(0, masks[0]) == 0
    # A tried pair plans on what it earned: told 1, it earned -5 once and -3 once.
    agent.update(0, 0, -5.0, 1, masks[1])
    agent.update(1, 0, 1.0, 2, masks[2])
    agent.update(2, 0, -3.0, 3, masks[3])
    rewards = agent.optimistic_rewards()
    assert (rewards[0, 0], rewards[1, 0], rewards[2, 0], rewards[3, 0]) == (-5.0, 1.0, -3.0, 1.0)


def test_onehot_tells_nothing() -> None:
    agent = make_agent("informed", 4, 2, seed=0)
    assert np.allclose(agent.optimistic_rewards(), 0.0)
    assert (agent.greedy_policy(np.ones((4, 2), dtype=np.int8)) == 0).all()
