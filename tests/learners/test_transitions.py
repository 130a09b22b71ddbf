"""Sparse transition counts (`learners/transitions.py`): checked on load, and counted exactly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from learner_worlds import (
    ModelSimulator,
    run_on_model,
)

from learners import LSPI, LearnerConfigError, RMax


@pytest.mark.parametrize("agent_class", [RMax, LSPI])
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
