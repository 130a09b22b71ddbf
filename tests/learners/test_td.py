"""The TD base (`learners/td.py`): one update both TD agents inherit."""

from __future__ import annotations

import numpy as np
import pytest

from learners import (
    Explore,
    LearnerConfigError,
    QLearning,
    TDAgent,
)


def test_td_learners_share_one_update() -> None:
    # Both TD learners inherit the update; with k = 0 the exploration function is Q itself, so fed the
    # same transitions (no act, whose RNG use differs) the two must build bit-identical tables.
    for agent_class in (QLearning, Explore):
        assert issubclass(agent_class, TDAgent) and "_learn" not in vars(agent_class)
    world = np.random.default_rng(11)
    settings = {"seed": 0, "gamma": 0.95, "alpha_schedule": "polynomial", "initial_q": 0.3}
    agents = (QLearning(6, 3, **settings), Explore(6, 3, k=0.0, **settings))
    masks = np.ones((6, 3), dtype=np.int8)  # the last mask shown per state, as the agents keep it
    for _ in range(2_000):
        state, next_state = (int(x) for x in world.integers(6, size=2))
        action = int(world.choice(np.flatnonzero(masks[state])))
        mask = (world.random(3) < 0.7).astype(np.int8)
        mask[world.integers(3)] = 1
        reward, terminated = float(world.normal()), bool(world.random() < 0.05)
        for agent in agents:
            agent.update(state, action, reward, next_state, mask, terminated=terminated)
        if not terminated:
            masks[next_state] = mask
    assert agents[0].q_values().tobytes() == agents[1].q_values().tobytes()
    np.testing.assert_array_equal(agents[0].visit_counts(), agents[1].visit_counts())
    with pytest.raises(LearnerConfigError, match="lambda_"):
        QLearning(2, 2, lambda_=0.9)  # an unknown keyword still fails when built directly
