"""Cycles of moves on a known move graph, for policy search over gaits and for keeping the gait an agent ran:
walking a cycle, its canonical rotation and key, the loops a policy settles into, the policy that reaches a cycle
and runs it, the edits a hill climb perturbs it by (shift it, lengthen or shorten a stroke, swap two moves, insert
or remove a pair of opposite moves), and the laps a trail of moves closes with the fastest one kept.

The graph is ``moves[s, a]``: the state action ``a`` leads to from ``s``, -1 where that is unknown or illegal.
Nothing here knows a grid: an "opposite" move is the one that undoes it in the graph, and every edit is checked
by walking it, so an edit that does not close, leaves the graph or revisits a state is no cycle.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

# An edit of a cycle: (actions that walk from the cycle's start to the new start, the new cycle's actions).
Edit = tuple[tuple[int, ...], tuple[int, ...]]
# Cycle keys are hashes below this, so that they fit a checkpoint's non-negative int64 counts.
KEY_LIMIT = 2**61 - 1


def follow(moves: np.ndarray, state: int, actions: tuple[int, ...]) -> int:
    """The state ``actions`` lead to from ``state``; -1 if a move is unknown or stays in place."""
    for action in actions:
        following = int(moves[state, action])
        if following < 0 or following == state:
            return -1
        state = following
    return state


def walk(moves: np.ndarray, start: int, actions: tuple[int, ...]) -> list[int] | None:
    """The states a cycle takes its actions in, ``start`` first; None unless every move is known and moves,
    the walk returns to ``start`` and visits no state twice (a stationary policy can then run it)."""
    states, state = [], start
    for action in actions:
        following = int(moves[state, action]) if state >= 0 else -1
        if following < 0 or following == state:
            return None
        states.append(state)
        state = following
    if state != start or len(set(states)) != len(states):
        return None
    return states


def canonical(states: list[int], actions: tuple[int, ...]) -> tuple[list[int], tuple[int, ...]]:
    """The cycle rotated to start at its lowest state, so that equal cycles read the same."""
    first = int(np.argmin(states))
    return states[first:] + states[:first], actions[first:] + actions[:first]


def cycle_key(states: list[int], actions: tuple[int, ...]) -> int:
    """A deterministic hash in [1, KEY_LIMIT) of a canonical cycle (the same in every process)."""
    key = len(states)
    for state, action in zip(states, actions, strict=True):
        key = (key * 1_000_003 + state * 31 + action + 1) % KEY_LIMIT
    return key or 1


def policy_loops(moves: np.ndarray, policy: np.ndarray) -> list[tuple[list[int], tuple[int, ...]]]:
    """Every loop of a stationary ``policy`` (state -> action) in the graph, canonical, in order of their lowest
    state: the policy settles into one of them from any state whose path stays in the graph."""
    n_states = moves.shape[0]
    following = moves[np.arange(n_states), policy]
    loops, done = [], np.zeros(n_states, dtype=bool)
    for first in range(n_states):
        position: dict[int, int] = {}
        state = first
        while state >= 0 and not done[state] and state not in position:
            position[state] = len(position)
            state = int(following[state])
        path = list(position)
        done[path] = True
        if state in position:
            loop = path[position[state] :]
            actions = tuple(int(policy[s]) for s in loop)
            if walk(moves, loop[0], actions) is not None:  # not a move that stays in place
                loops.append(canonical(loop, actions))
    return loops


def inverse_actions(moves: np.ndarray) -> np.ndarray:
    """(n_actions,) the action that most often undoes each action in the graph; n_actions where none does."""
    n_states, n_actions = moves.shape
    sources = np.arange(n_states)
    inverse = np.full(n_actions, n_actions, dtype=np.int64)
    for action in range(n_actions):
        targets = moves[:, action]
        moving = (targets >= 0) & (targets != sources)
        undone = [int((moves[targets[moving], other] == sources[moving]).sum()) for other in range(n_actions)]
        if max(undone) > 0:
            inverse[action] = int(np.argmax(undone))
    return inverse


def reach_policy(moves: np.ndarray, states: list[int], actions: tuple[int, ...]) -> np.ndarray:
    """(n_states,) the cycle's action on the cycle, elsewhere the lowest action on a shortest path to it in the
    graph; -1 where the cycle cannot be reached."""
    n_states, n_actions = moves.shape
    policy = np.full(n_states, -1, dtype=np.int64)
    policy[states] = actions
    reached = np.zeros(n_states, dtype=bool)
    reached[states] = True
    # The moves grouped by the state they lead to, so each round of the breadth-first search backwards from
    # the cycle looks only at the moves into the states reached last.
    edges = np.flatnonzero(moves.ravel() >= 0)
    edges = edges[np.argsort(moves.ravel()[edges], kind="stable")]
    bounds = np.searchsorted(moves.ravel()[edges], np.arange(n_states + 1))
    frontier = np.asarray(states, dtype=np.int64)
    while frontier.size:
        lengths = bounds[frontier + 1] - bounds[frontier]
        offsets = np.repeat(bounds[frontier] - (np.cumsum(lengths) - lengths), lengths)
        incoming = edges[offsets + np.arange(lengths.sum())]
        incoming = np.unique(incoming[~reached[incoming // n_actions]])  # sorted: by state, then action
        sources = incoming // n_actions
        first = np.r_[True, sources[1:] != sources[:-1]] if sources.size else np.zeros(0, dtype=bool)
        frontier = sources[first]
        policy[frontier] = incoming[first] % n_actions
        reached[frontier] = True
    return policy


def longest_line(moves: np.ndarray) -> int:
    """The most times one action can be repeated in the graph (on a grid, its longest side in moves)."""
    n_states, n_actions = moves.shape
    longest = 0
    for action in range(n_actions):
        at, length = np.arange(n_states), 0
        while at.size and length < n_states:  # a ring of one action would go on for ever
            following = moves[at, action]
            at = following[(following >= 0) & (following != at)]
            length += 1 if at.size else 0
        longest = max(longest, length)
    return longest


def doubling_steps(largest: int) -> tuple[int, ...]:
    """1, 2, 4, ... up to ``largest`` (1 at least)."""
    return tuple(2**i for i in range(max(1, largest).bit_length()))


def apply_edit(moves: np.ndarray, start: int, edit: Edit) -> tuple[list[int], tuple[int, ...]] | None:
    """The canonical cycle ``edit`` makes of the cycle that starts at ``start``; None if it is no cycle."""
    start_walk, actions = edit
    first = follow(moves, start, start_walk)
    states = walk(moves, first, actions) if first >= 0 else None
    return None if states is None else canonical(states, actions)


def coarse_edits(actions: tuple[int, ...], inverse: np.ndarray, steps: tuple[int, ...]) -> Iterator[Edit]:
    """Changes of the cycle's shape by ``k`` moves for each k in ``steps``:

    - the whole cycle shifted k moves along any action;
    - a run of one move and a later run of its opposite both lengthened by k (the stroke grows), or both
      shortened by k, with the start kept or moved k back along the run (the stroke's other end moves);
    - two consecutive moves swapped (the walk takes the other corner of a lattice square).
    """
    n_actions = len(inverse)
    for k in steps:
        for action in range(n_actions):
            yield (action,) * k, actions
    runs = _runs(actions)
    for k in steps:
        for first, (i, length_i, move) in enumerate(runs):
            opposite = int(inverse[move])
            if opposite == n_actions:
                continue
            for j, length_j, other in runs[first + 1 :]:
                if other != opposite:
                    continue
                # Insert or drop at the end of each run; the later run's position first, so i stays valid.
                grown = (*actions[: j + length_j], *(other,) * k, *actions[j + length_j :])
                grown = (*grown[: i + length_i], *(move,) * k, *grown[i + length_i :])
                yield (), grown
                yield (opposite,) * k, grown
                if length_i > k and length_j > k:
                    shrunk = (*actions[: j + length_j - k], *actions[j + length_j :])
                    shrunk = (*shrunk[: i + length_i - k], *shrunk[i + length_i :])
                    yield (), shrunk
                    yield (move,) * k, shrunk
    for i in range(len(actions) - 1):
        if actions[i] != actions[i + 1]:
            yield (), (*actions[:i], actions[i + 1], actions[i], *actions[i + 2 :])
    if len(actions) > 1 and actions[-1] != actions[0]:
        # Swapping the last and the first move starts the cycle where its last move was taken.
        yield actions[:-1], (actions[0], actions[-1], *actions[1:-1])


def fine_edits(actions: tuple[int, ...], inverse: np.ndarray) -> Iterator[Edit]:
    """Cycles one pair of opposite moves away: a move and a later opposite one removed (the stretch between them
    shifts back one step), or inserted (it shifts out one step)."""
    n_actions, length = len(inverse), len(actions)
    for i in range(length):
        for j in range(i + 1, length):
            if length > 2 and inverse[actions[i]] == actions[j]:
                yield (), actions[:i] + actions[i + 1 : j] + actions[j + 1 :]
    for move in range(n_actions):
        opposite = int(inverse[move])
        if opposite == n_actions:
            continue
        for i in range(length + 1):
            for j in range(i, length + 1):
                yield (), (*actions[:i], move, *actions[i:j], opposite, *actions[j:])


def random_fine_edit(actions: tuple[int, ...], inverse: np.ndarray, rng: np.random.Generator) -> Edit | None:
    """One of ``fine_edits`` at random, drawn without listing them all (a long cycle has thousands); None if
    there is none (no move has an opposite)."""
    n_actions, length = len(inverse), len(actions)
    removals = [(i, j) for i in range(length) for j in range(i + 1, length) if inverse[actions[i]] == actions[j]]
    removals = removals if length > 2 else []
    movable = [move for move in range(n_actions) if inverse[move] != n_actions]
    placements = (length + 1) * (length + 2) // 2  # positions i <= j for a move and its opposite
    if not removals and not movable:
        return None
    pick = int(rng.integers(len(removals) + len(movable) * placements))
    if pick < len(removals):
        i, j = removals[pick]
        return (), actions[:i] + actions[i + 1 : j] + actions[j + 1 :]
    move, place = divmod(pick - len(removals), placements)
    later = int((np.sqrt(8 * place + 1) - 1) / 2)  # place = later (later + 1) / 2 + first, first <= later
    later += int((later + 1) * (later + 2) // 2 <= place) - int(later * (later + 1) // 2 > place)  # rounding
    first = place - later * (later + 1) // 2
    move = movable[move]
    return (), (*actions[:first], move, *actions[first:later], int(inverse[move]), *actions[later:])


def _runs(actions: tuple[int, ...]) -> list[tuple[int, int, int]]:
    """Maximal runs of one move, as (first index, length, move)."""
    runs: list[tuple[int, int, int]] = []
    for index, action in enumerate(actions):
        if runs and runs[-1][2] == action:
            first, length, _ = runs[-1]
            runs[-1] = (first, length + 1, action)
        else:
            runs.append((index, 1, action))
    return runs


def step_trail(
    states: np.ndarray, actions: np.ndarray, rewards: np.ndarray, step: tuple[int, int, float, int]
) -> tuple[list[int], tuple[int, ...], float] | None:
    """Extend the trail of moves just run by ``step`` = (state, action, reward, next state), in place, and return
    the lap it closes: (its canonical states, actions, mean reward), or None.

    The trail is the path since the last lap, no state twice: ``states`` (capacity + 1,) its states then the
    state it ends in, -1 after; ``actions`` and ``rewards`` (capacity,) its moves. A step that returns to a state
    on the trail closes the cycle from there, run as a whole just now; the trail then keeps the part after that
    state's first move. A step from another state than the trail's end (a reset) starts a new trail."""
    state, action, reward, following = step
    length = int(np.count_nonzero(states >= 0)) - 1
    if length < 0 or states[length] != state:
        states[:] = -1
        states[0], length = state, 0
    actions[length], rewards[length], states[length + 1] = action, reward, following
    length += 1
    found = np.flatnonzero(states[:length] == following)
    if found.size == 0:
        return None
    first = int(found[0])
    lap_states, lap_actions = canonical(states[first:length].tolist(), tuple(actions[first:length].tolist()))
    speed = float(rewards[first:length].mean())
    kept = length - first - 1  # the moves after the lap's first one stay on the trail
    states[: kept + 1] = states[first + 1 : length + 1].copy()
    states[kept + 1 :] = -1
    actions[:kept], rewards[:kept] = actions[first + 1 : length].copy(), rewards[first + 1 : length].copy()
    actions[kept:], rewards[kept:] = 0, 0.0
    return lap_states, lap_actions, speed


def keep_faster(
    gait_states: np.ndarray,
    gait_actions: np.ndarray,
    gait_speed: np.ndarray,
    lap: tuple[list[int], tuple[int, ...], float],
) -> bool:
    """Keep ``lap`` as the gait (in place: ``gait_states`` -1 padded, ``gait_actions`` 0 padded, ``gait_speed``
    (1,)) if it runs faster than the gait's last measured lap, or re-measure the gait if it is the gait; True if
    the gait changed. A lap of the kept gait sets its speed to the latest lap's, so a gait that slowed can lose."""
    states, actions, speed = lap
    length = int(np.count_nonzero(gait_states >= 0))
    same = length == len(states) and gait_states[:length].tolist() == states and tuple(gait_actions[:length]) == actions
    if same:
        gait_speed[0] = speed
        return False
    if length and speed <= gait_speed[0]:
        return False
    gait_states[:], gait_actions[:] = -1, 0
    gait_states[: len(states)], gait_actions[: len(states)], gait_speed[0] = states, actions, speed
    return True
