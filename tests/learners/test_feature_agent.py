"""The feature agents' base (`learners/feature_agent.py`): feature matrices checked, named feature sets, checkpoints
that keep them.
"""

from __future__ import annotations

import numpy as np
import pytest
from learner_worlds import (
    ModelSimulator,
    lake,
    run_on_model,
)

from learners import (
    LearnerConfigError,
    make_agent,
)


def test_a_named_feature_set_needs_its_matrix_and_tabular_agents_take_none() -> None:
    with pytest.raises(LearnerConfigError, match="needs its feature matrix"):
        make_agent("approx", 4, 2, feature_set="tiles")
    with pytest.raises(LearnerConfigError, match="tabular"):
        make_agent("qlearning", 4, 2, np.ones((4, 2, 1)))


@pytest.mark.parametrize("name", ["approx", "lspi"])
def test_checkpoint_keeps_the_features(name: str) -> None:
    phi = np.random.default_rng(0).random((16, 4, 5)) + 0.1
    agent = make_agent(name, 16, 4, phi, seed=1, feature_set="custom")
    run_on_model(agent, ModelSimulator(lake(), seed=0), 200)
    rebuilt = type(agent).from_state_dict(agent.state_dict())
    np.testing.assert_array_equal(rebuilt._features, phi)
    np.testing.assert_array_equal(rebuilt.q_values(), agent.q_values())
    assert rebuilt.hyperparameters() == agent.hyperparameters()
