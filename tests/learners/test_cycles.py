"""Edits of gait cycles (`learners/cycles.py`) on a lattice of moves."""

from __future__ import annotations

import numpy as np
from learner_worlds import (
    HANDS,
    lattice,
)

from learners.cycles import (
    canonical,
    coarse_edits,
    fine_edits,
    follow,
    inverse_actions,
    random_fine_edit,
    walk,
)


def test_edits_of_a_lattice_cycle_are_its_neighbours() -> None:
    next_states, _, _ = lattice()
    inverse = inverse_actions(next_states)
    assert inverse.tolist() == [1, 0, 3, 2]
    start, actions = 2 * HANDS, (2, 1, 3, 0)  # the square above
    cycles = set()
    for start_walk, edited in [*coarse_edits(actions, inverse, (1,)), *fine_edits(actions, inverse)]:
        first = follow(next_states, start, start_walk)
        states = walk(next_states, first, edited) if first >= 0 else None
        if states is not None:
            cycles.add(tuple(canonical(states, edited)[0]))
    assert (HANDS, 2 * HANDS, 2 * HANDS + 1, 2 * HANDS + 2, HANDS + 2, HANDS + 1) in cycles  # the stroke grown
    assert (HANDS + 1, 2 * HANDS + 1, 2 * HANDS + 2, HANDS + 2) in cycles  # shifted one hand bucket up
    assert walk(next_states, 0, (3,)) is None  # off the lattice
    assert walk(next_states, 0, (0, 1, 0, 1)) is None  # revisits a state


def test_a_random_pair_edit_is_any_of_them() -> None:
    inverse, rng = np.array([1, 0, 3, 2]), np.random.default_rng(0)
    for actions in [(0, 1), (0, 0, 2, 1, 1, 3)]:
        drawn = {random_fine_edit(actions, inverse, rng) for _ in range(20_000)}
        assert drawn == set(fine_edits(actions, inverse))
    assert random_fine_edit((0,), np.array([1]), rng) is None  # no move has an opposite
