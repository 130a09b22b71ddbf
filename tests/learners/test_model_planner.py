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


def test_greedy_actions_keep_the_gait_run_until_a_lap_runs_faster() -> None:
    # From state 0, action 0 goes round 0 -> 1 -> 0 (gait A), action 1 round 0 -> 2 -> 0 (gait B).
    moves = np.array([[1, 2], [0, 1], [2, 0]])
    agent = ConstantOptimism(3, 2, None, moves, seed=0, reward_bound=1.0)
    mask = np.ones(2, dtype=np.int8)
    masks = np.ones((3, 2), dtype=np.int8)

    def laps(steps: list[tuple[int, int, float, int]], times: int) -> None:
        for _ in range(times):
            for state, action, reward, following in steps:
                agent.update(state, action, reward, following, mask)

    laps([(0, 0, 0.9, 1), (1, 0, 0.9, 0)], 1)  # one lap of A at 0.9: its first lap, which does not count yet
    assert agent.kept_gait() is None
    laps([(0, 0, 0.5, 1), (1, 0, 0.5, 0)], 1)  # the second lap in a row: A is kept at its latest lap's 0.5
    assert agent.kept_gait() == ([0, 1], (0, 0), 0.5)
    agent.update(0, 1, 0.9, 2, mask)
    agent.update(1, 0, 0.5, 0, mask)  # not from state 2, where the trail ended: a reset, no lap
    agent.update(2, 1, 0.9, 0, mask)
    # B's pairs average 0.9, more than A's (0.7 and 0.63), but B never ran as a whole: greedy actions stay on A.
    assert agent.greedy_policy(masks)[[0, 1]].tolist() == [0, 0]
    laps([(0, 1, 0.2, 2), (2, 1, 0.2, 0)], 2)  # two laps of B at 0.2: slower, A stays
    assert agent.kept_gait() == ([0, 1], (0, 0), 0.5)
    laps([(0, 1, 1.0, 2), (2, 1, 1.0, 0)], 2)  # two laps of B at 1.0: B replaces A
    assert agent.kept_gait() == ([0, 2], (1, 1), 1.0)
    assert agent.greedy_policy(masks)[[0, 2]].tolist() == [1, 1]
    restored = ConstantOptimism(3, 2, None, moves, seed=1, reward_bound=1.0)
    restored.load_state_dict(agent.state_dict())
    assert restored.kept_gait() == agent.kept_gait()
    assert (restored.last_lap, restored.lap_streak) == (agent.last_lap, agent.lap_streak)
