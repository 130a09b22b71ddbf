"""Sparse transition counts (`learners/transitions.py`): counted in sorted place, restored, and checked on load."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from learner_worlds import (
    ModelSimulator,
    run_on_model,
)

from learners import LSPI, LearnerConfigError, RMax
from learners.transitions import TERMINAL, TRANSITION_ARRAYS, SparseTransitions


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


class Counts(SparseTransitions):
    """The mixin alone, on 3 states x 2 actions."""

    def __init__(self) -> None:
        self.n_states, self.n_actions = 3, 2
        self._reset_transitions()


def test_counts_are_kept_sorted_by_pair_then_next_state_with_the_terminal_first() -> None:
    counts = Counts()
    for pair, next_state in [(3, 2), (1, 0), (3, 0), (1, 0), (3, TERMINAL), (0, 1), (3, 2), (3, 2)]:
        counts._count_transition(pair, next_state)
    pairs, next_states, numbers = counts.transition_entries()
    assert list(zip(pairs.tolist(), next_states.tolist(), numbers.tolist(), strict=True)) == [
        (0, 1, 1),
        (1, 0, 2),
        (3, TERMINAL, 1),
        (3, 0, 1),
        (3, 2, 3),
    ]
    with pytest.raises(ValueError, match="read-only"):
        numbers[0] = 5


def test_restored_arrays_are_indexed_so_counting_goes_on_where_it_stopped() -> None:
    counts = Counts()
    for pair, next_state in [(5, 1), (2, 2), (5, 1)]:
        counts._count_transition(pair, next_state)
    restored = Counts()
    restored._transition_pairs, restored._transition_next_states, restored._transition_counts = (
        array.copy() for array in counts.transition_entries()
    )
    restored._index_transitions()
    restored._count_transition(5, 1)  # an entry that exists: counted, not inserted
    restored._count_transition(2, 0)  # a new one: inserted before (2, 2)
    pairs, next_states, numbers = restored.transition_entries()
    assert pairs.tolist() == [2, 2, 5] and next_states.tolist() == [0, 2, 1] and numbers.tolist() == [1, 1, 3]


def test_the_counts_must_add_up_exactly_or_at_most_as_the_agent_says() -> None:
    counts = Counts()
    visits = np.zeros((3, 2), dtype=np.int64)
    for pair in (1, 1, 4):
        counts._count_transition(pair, 0)
        visits.reshape(-1)[pair] += 1
    arrays = dict(zip(TRANSITION_ARRAYS, counts.transition_entries(), strict=True))
    counts._check_transitions({"arrays": {**arrays, "counts": visits}}, exact=True)  # they add up
    visits.reshape(-1)[4] += 1  # a terminated transition: counted as a visit, with no next state
    counts._check_transitions({"arrays": {**arrays, "counts": visits}}, exact=False)
    with pytest.raises(LearnerConfigError, match="add up"):
        counts._check_transitions({"arrays": {**arrays, "counts": visits}}, exact=True)
