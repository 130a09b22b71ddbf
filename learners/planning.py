"""Exact planning in O(S·A) memory on a deterministic model (each (state, action) has one next state), and on a
stochastic one given sparsely (`sparse_policy_iteration`).

A deterministic policy on such a model is a functional graph (every state has one successor), so its
discounted value ``V(s) = sum_k gamma^k r(pi^k(s))`` is found by pointer doubling: after round j each state
holds the discounted sum of its next 2^j rewards and a pointer 2^j steps ahead, so ~log2(horizon) gathers of
size S evaluate the policy to machine precision, with no S x S matrix and no linear solve. Policy iteration
then needs a few such evaluations, warm-started from the last policy.
"""

from __future__ import annotations

import math

import numpy as np

# A switch of action needs this relative improvement, so ties and rounding cannot make policy iteration cycle.
SWITCH_RTOL = 1e-9
# Policy iteration stops after this many rounds at most; warm-started it usually needs one to three.
MAX_ROUNDS = 100
# A stochastic model's reduced system (the states whose move has several outcomes) is solved densely up to
# this size (8 MB), and by value iteration beyond, at most MAX_SWEEPS sweeps (gamma = 0.99 needs ~3,000).
MAX_DENSE_STATES = 1024
MAX_SWEEPS = 100_000


def row_max(values: np.ndarray) -> np.ndarray:
    """``values.max(axis=1)`` of an (S, A) array, column by column: numpy reduces along a short contiguous axis
    about 15x slower (measured on (1617, 4): 115 µs against 7.5 µs)."""
    best = values[:, 0].copy()
    for column in range(1, values.shape[1]):
        np.maximum(best, values[:, column], out=best)
    return best


def doubling_rounds(gamma: float) -> int:
    """Rounds of pointer doubling after which the neglected tail, gamma^(2^rounds), is below 1e-17."""
    if gamma <= 0.0:
        return 0
    horizon = math.log(1e-17) / math.log(gamma)  # steps until gamma^steps < 1e-17
    return max(1, math.ceil(math.log2(max(horizon, 1.0))))


def policy_values(successors: np.ndarray, rewards: np.ndarray, gamma: float, rounds: int) -> np.ndarray:
    """``V(s) = sum_k gamma^k rewards[succ^k(s)]`` for a functional graph ``successors`` (S,) -> (S,).

    ``rounds`` is ``doubling_rounds(gamma)``; the values are exact up to a relative 1e-17 of the largest reward.
    """
    values = rewards.astype(np.float64, copy=True)
    pointer = successors
    factor = gamma
    for _ in range(rounds):
        values += factor * values[pointer]
        pointer = pointer[pointer]
        factor *= factor
    return values


def policy_iteration(
    rewards: np.ndarray,
    next_states: np.ndarray,
    legal: np.ndarray,
    gamma: float,
    policy: np.ndarray,
    values: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The optimal (Q, V, policy) of the deterministic model ``rewards``, ``next_states`` (both (S, A)).

    ``legal`` (S, A) booleans says which actions each state allows (at least one each); ``policy`` (S,) is the
    warm start. A pair whose next state is itself with reward r is worth ``r / (1 - gamma)``: that is how a
    caller values a pair it knows nothing about (R-max's "R_max forever"). ``values`` (S,), if given (say the
    last plan's), first improve ``policy`` greedily by one backup: after a small change of the model that greedy
    policy is often optimal already, and one evaluation confirms it where two would be needed from ``policy``.
    """
    states = np.arange(rewards.shape[0])
    rounds = doubling_rounds(gamma)
    policy = policy.copy()
    illegal = ~legal[states, policy]
    policy[illegal] = np.argmax(legal[illegal], axis=1)
    tolerance = SWITCH_RTOL * max(1.0, float(np.abs(rewards).max(initial=0.0)) / max(1e-12, 1.0 - gamma))
    evaluated = values is None  # whether ``values`` are the current policy's own
    for _ in range(MAX_ROUNDS):
        if evaluated:
            values = policy_values(next_states[states, policy], rewards[states, policy], gamma, rounds)
        assert values is not None  # evaluated on the first round when none were given
        q = rewards + gamma * values[next_states]
        masked = np.where(legal, q, -np.inf)
        best = row_max(masked)
        better = q[states, policy] < best - tolerance
        if evaluated and not better.any():
            break
        policy = np.where(better, masked.argmax(axis=1), policy)
        evaluated = True
    return q, best, policy


def sparse_policy_values(
    rewards: np.ndarray,
    outcome_states: np.ndarray,
    outcome_next_states: np.ndarray,
    outcome_probabilities: np.ndarray,
    gamma: float,
    rounds: int,
    values: np.ndarray | None = None,
) -> np.ndarray:
    """``V = rewards + gamma P V`` for one policy: ``rewards`` (S,), and P as sparse rows, one entry per outcome.

    Entry i says the policy's move from ``outcome_states[i]`` reaches ``outcome_next_states[i]`` with
    probability ``outcome_probabilities[i]``; a state's probabilities sum to at most 1, the rest ending the
    episode (worth 0). The states with one outcome form a functional graph, followed by pointer doubling as in
    `policy_values` until it reaches a state with several (the set D); V on D then solves the reduced system
    ``x = c + W x``, densely if D has at most MAX_DENSE_STATES states (exact), else by value iteration warm-started
    from ``values`` (S,) (to a relative 1e-12). Memory O(S + outcomes + min(|D|, MAX_DENSE_STATES)²).
    """
    n_states = rewards.shape[0]
    outcomes = np.bincount(outcome_states, minlength=n_states)
    single = outcomes == 1
    several = outcomes > 1
    # Pointer doubling with states of D absorbing (no reward, factor 1): after it, each state holds the
    # discounted reward until it reaches D (or forever), the state of D reached, and the discount on arrival.
    sums = np.where(several, 0.0, rewards.astype(np.float64))
    factors = np.where(several, 1.0, 0.0)  # a state with no outcome ends the episode after its reward
    pointer = np.arange(n_states)
    chosen = single[outcome_states]
    pointer[outcome_states[chosen]] = outcome_next_states[chosen]
    factors[outcome_states[chosen]] = gamma * outcome_probabilities[chosen]
    for _ in range(rounds):
        sums += factors * sums[pointer]
        factors = factors * factors[pointer]
        pointer = pointer[pointer]
    reduced = np.flatnonzero(several)
    if reduced.size == 0:
        return sums
    index = np.full(n_states, -1)
    index[reduced] = np.arange(reduced.size)
    # x(t) = r(t) + gamma sum_i p_i (sums(n_i) + factors(n_i) x(pointer(n_i))) over t's outcomes n_i; a pointer
    # outside D means the path never reached D within the horizon (its factor is below 1e-17).
    entries = np.flatnonzero(several[outcome_states])
    following = outcome_next_states[entries]
    weights = gamma * outcome_probabilities[entries]
    constants = rewards[reduced] + np.bincount(
        index[outcome_states[entries]], weights=weights * sums[following], minlength=reduced.size
    )
    rows, columns = index[outcome_states[entries]], index[pointer[following]]
    inside = columns >= 0
    rows, columns, weights = rows[inside], columns[inside], (weights * factors[following])[inside]
    warm = None if values is None else values[reduced].astype(np.float64)
    solution = _solve_reduced(constants, rows, columns, weights, gamma, warm)
    landed = index[pointer] >= 0
    sums[landed] += factors[landed] * solution[index[pointer[landed]]]
    return sums


def _solve_reduced(
    constants: np.ndarray,
    rows: np.ndarray,
    columns: np.ndarray,
    weights: np.ndarray,
    gamma: float,
    warm: np.ndarray | None,
) -> np.ndarray:
    """x = c + W x with W sparse (entries ``weights`` at ``rows``, ``columns``, each row summing to at most gamma):
    densely up to MAX_DENSE_STATES unknowns (exact), else by value iteration from ``warm`` (to a relative 1e-12)."""
    size = constants.size
    if size <= MAX_DENSE_STATES:
        system = np.eye(size)
        np.add.at(system, (rows, columns), -weights)
        return np.linalg.solve(system, constants)
    solution = constants.copy() if warm is None else warm
    tolerance = 1e-12 * max(1.0, float(np.abs(constants).max()) / max(1e-12, 1.0 - gamma))
    for _ in range(MAX_SWEEPS):  # W's rows sum to at most gamma: the error shrinks by gamma a sweep
        updated = constants + np.bincount(rows, weights=weights * solution[columns], minlength=size)
        change = float(np.abs(updated - solution).max())
        solution = updated
        if change * gamma <= tolerance * (1.0 - gamma):
            break
    return solution


def sparse_policy_iteration(
    rewards: np.ndarray,
    outcome_pairs: np.ndarray,
    outcome_next_states: np.ndarray,
    outcome_probabilities: np.ndarray,
    legal: np.ndarray,
    gamma: float,
    policy: np.ndarray,
    values: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The optimal (Q, V, policy) of a stochastic model given sparsely, as `policy_iteration` for a deterministic one.

    ``rewards`` (S, A) are the expected rewards; outcome i says the flat pair ``outcome_pairs[i]`` (state * A +
    action) reaches ``outcome_next_states[i]`` with probability ``outcome_probabilities[i]``, a pair's
    probabilities summing to at most 1 (the rest ends the episode, worth 0: a pair with no outcome is worth its
    reward alone, which is how a caller values a pair it knows nothing about). ``legal`` and ``policy`` are as
    for `policy_iteration`; ``values`` (S,) warm-start the iterative evaluation of a large stochastic part.
    Memory and time per round O(S·A + outcomes), plus the reduced system of `sparse_policy_values`.
    """
    n_states, n_actions = rewards.shape
    states = np.arange(n_states)
    rounds = doubling_rounds(gamma)
    outcome_states, outcome_actions = np.divmod(outcome_pairs, n_actions)
    policy = policy.copy()
    illegal = ~legal[states, policy]
    policy[illegal] = np.argmax(legal[illegal], axis=1)
    tolerance = SWITCH_RTOL * max(1.0, float(np.abs(rewards).max(initial=0.0)) / max(1e-12, 1.0 - gamma))
    flat_rewards = rewards.reshape(-1)
    for _ in range(MAX_ROUNDS):
        chosen = outcome_actions == policy[outcome_states]
        values = sparse_policy_values(
            rewards[states, policy],
            outcome_states[chosen],
            outcome_next_states[chosen],
            outcome_probabilities[chosen],
            gamma,
            rounds,
            values,
        )
        continuation = np.bincount(
            outcome_pairs, weights=outcome_probabilities * values[outcome_next_states], minlength=flat_rewards.size
        )
        q = (flat_rewards + gamma * continuation).reshape(n_states, n_actions)
        masked = np.where(legal, q, -np.inf)
        best = row_max(masked)
        better = q[states, policy] < best - tolerance
        if not better.any():
            break
        policy = np.where(better, masked.argmax(axis=1), policy)
    return q, best, policy
