"""The planning base of linucb and gp (`learners/model_planner.py`): tried pairs plan on their own means, untried
ones on the subclass's optimism, and greedy actions plan on the tried pairs alone."""

from __future__ import annotations

import numpy as np

from learners.model_planner import ModelPlanner, ModelPlannerSettings


class ConstantOptimism(ModelPlanner):
    """Every untried pair is worth R_max: plain R-max with m = 1 on the move model."""

    name = ""  # not registered
    settings_class = ModelPlannerSettings

    def _untried_rewards(self) -> np.ndarray:
        return np.full((self.n_states, self.n_actions), self.settings.reward_bound)

    def _replans(self, first: bool) -> bool:
        return True

    def _learn_model(self, state: int, action: int, first: bool, old_mean: float, new_mean: float) -> None:
        pass


def test_it_tries_every_pair_then_exploits_the_tried_loop() -> None:
    # A ring of 6 states: action 0 forward (reward 1 from state 5, 0 elsewhere), action 1 stays (reward 0.1).
    moves = np.stack([(np.arange(6) + 1) % 6, np.arange(6)], axis=1)
    rewards = np.zeros((6, 2))
    rewards[5, 0], rewards[:, 1] = 1.0, 0.1
    agent = ConstantOptimism(6, 2, None, moves, seed=0, reward_bound=1.0)
    masks = np.ones((6, 2), dtype=np.int8)
    assert agent.optimistic_rewards().min() == 1.0
    state = 0
    for _ in range(40):
        action = agent.act(state, masks[state])
        agent.update(state, action, float(rewards[state, action]), int(moves[state, action]), masks[state])
        state = int(moves[state, action])
    assert agent.exploration_level() == 0.0
    np.testing.assert_allclose(agent.sample_means(), rewards)
    # Going round earns 1/6 per decision, more than staying: the greedy policy goes round.
    assert (agent.greedy_policy(masks) == 0).all()
