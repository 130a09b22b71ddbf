"""Gait cycles in a move graph (`learners/cycles.py`): walks, loops, routes and edits, on a lattice and on a 2 x 3 grid
drawn by hand."""

from __future__ import annotations

import numpy as np
from learner_worlds import (
    HANDS,
    lattice,
)

from learners.cycles import (
    apply_edit,
    canonical,
    coarse_edits,
    cycle_key,
    doubling_steps,
    fine_edits,
    follow,
    inverse_actions,
    keep_faster,
    longest_line,
    policy_loops,
    random_fine_edit,
    reach_policy,
    step_trail,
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


# ----- a 2 x 3 grid drawn by hand ---------------------------------------------------------------------------
# States are row * 3 + column:   0 1 2
#                                3 4 5
# Actions: 0 down (row + 1), 1 up, 2 right (column + 1), 3 left; -1 off the grid.
DOWN, UP, RIGHT, LEFT = range(4)
GRID = np.array(
    [
        [3, -1, 1, -1],
        [4, -1, 2, 0],
        [5, -1, -1, 1],
        [-1, 0, 4, -1],
        [-1, 1, 5, 3],
        [-1, 2, -1, 4],
    ]
)
SQUARE = (RIGHT, DOWN, LEFT, UP)  # from state 0: 0 -> 1 -> 4 -> 3 -> 0


def test_a_walk_follows_the_moves_and_a_cycle_reads_the_same_from_any_start() -> None:
    assert follow(GRID, 0, (RIGHT, RIGHT, DOWN)) == 5
    assert follow(GRID, 0, (UP,)) == -1  # off the grid
    assert walk(GRID, 0, SQUARE) == [0, 1, 4, 3]
    assert walk(GRID, 0, (RIGHT, DOWN)) is None  # does not come back
    rotated = walk(GRID, 4, (LEFT, UP, RIGHT, DOWN))
    assert rotated == [4, 3, 0, 1]
    assert canonical(rotated, (LEFT, UP, RIGHT, DOWN)) == ([0, 1, 4, 3], SQUARE)
    assert cycle_key(*canonical(rotated, (LEFT, UP, RIGHT, DOWN))) == cycle_key([0, 1, 4, 3], SQUARE)
    assert cycle_key([0, 1, 4, 3], SQUARE) != cycle_key([1, 2, 5, 4], SQUARE)


def test_a_policys_loops_are_the_cycles_it_settles_into() -> None:
    # Around the left square from 0, 1, 4, 3; state 2 leads into it (left), 5 too (left to 4).
    policy = np.array([RIGHT, DOWN, LEFT, UP, LEFT, LEFT])
    assert policy_loops(GRID, policy) == [([0, 1, 4, 3], SQUARE)]
    # Two loops of two states each: 0 <-> 1 and 4 <-> 5; 2 and 3 lead into them.
    policy = np.array([RIGHT, LEFT, LEFT, RIGHT, RIGHT, LEFT])
    assert policy_loops(GRID, policy) == [([0, 1], (RIGHT, LEFT)), ([4, 5], (RIGHT, LEFT))]
    # A move off the grid ends the path: no loop.
    assert policy_loops(GRID, np.full(6, UP)) == []


def test_the_inverse_moves_the_longest_lines_and_the_way_to_a_cycle() -> None:
    assert inverse_actions(GRID).tolist() == [UP, DOWN, LEFT, RIGHT]
    assert longest_line(GRID) == 2  # two moves right along a row of three
    assert longest_line(GRID[:, :2]) == 1  # down or up: one move across two rows
    assert doubling_steps(5) == (1, 2, 4) and doubling_steps(0) == (1,)
    # To the right square (1 -> 2 -> 5 -> 4): from 0 one move right, from 3 one move right (to 4).
    policy = reach_policy(GRID, [1, 2, 5, 4], (RIGHT, DOWN, LEFT, UP))
    assert policy.tolist() == [RIGHT, RIGHT, DOWN, RIGHT, UP, LEFT]
    # A cycle no state can reach from outside: the rest stays -1.
    isolated = np.array([[1, -1], [0, -1], [-1, -1]])
    assert reach_policy(isolated, [0, 1], (0, 0)).tolist() == [0, 0, -1]


def test_an_edit_that_makes_a_cycle_is_applied_and_one_that_does_not_is_none() -> None:
    # Shift the left square one column right: walk right once from its start, then the same moves.
    assert apply_edit(GRID, 0, ((RIGHT,), SQUARE)) == ([1, 2, 5, 4], SQUARE)
    # Shifted twice it leaves the grid.
    assert apply_edit(GRID, 0, ((RIGHT, RIGHT), SQUARE)) is None


def test_a_trail_closes_laps_and_the_fastest_lap_is_kept() -> None:
    states, actions, rewards = np.full(5, -1), np.zeros(4, dtype=np.int64), np.zeros(4)
    assert step_trail(states, actions, rewards, (0, 1, 0.0, 1)) is None
    assert step_trail(states, actions, rewards, (1, 2, 1.0, 2)) is None
    lap = step_trail(states, actions, rewards, (2, 3, 2.0, 1))  # back to 1: the lap 1 -> 2 -> 1
    assert lap == ([1, 2], (2, 3), 1.5)
    assert states.tolist() == [2, 1, -1, -1, -1] and actions[0] == 3  # the trail after the lap's first move
    assert step_trail(states, actions, rewards, (1, 2, 1.0, 2)) == ([1, 2], (2, 3), 1.5)  # the next lap
    assert step_trail(states, actions, rewards, (3, 0, 0.0, 0)) is None  # a jump: a new trail from 3
    assert states.tolist() == [3, 0, -1, -1, -1]
    gait_states, gait_actions, gait_speed = np.full(4, -1), np.zeros(4, dtype=np.int64), np.zeros(1)
    assert keep_faster(gait_states, gait_actions, gait_speed, ([1, 2], (2, 3), 1.5))
    assert not keep_faster(gait_states, gait_actions, gait_speed, ([0, 3], (1, 1), 1.5))  # not faster
    assert not keep_faster(gait_states, gait_actions, gait_speed, ([1, 2], (2, 3), 0.5))  # re-measured
    assert gait_speed[0] == 0.5
    assert keep_faster(gait_states, gait_actions, gait_speed, ([0, 3], (1, 1), 1.0))
    assert gait_states.tolist() == [0, 3, -1, -1] and gait_speed[0] == 1.0
