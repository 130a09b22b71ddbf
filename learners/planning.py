"""Exact planning on a deterministic model in O(S·A) memory: each (state, action) has one next state.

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
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The optimal (Q, V, policy) of the deterministic model ``rewards``, ``next_states`` (both (S, A)).

    ``legal`` (S, A) booleans says which actions each state allows (at least one each); ``policy`` (S,) is the
    warm start. A pair whose next state is itself with reward r is worth ``r / (1 - gamma)``: that is how a
    caller values a pair it knows nothing about (R-max's "R_max forever").
    """
    states = np.arange(rewards.shape[0])
    rounds = doubling_rounds(gamma)
    policy = policy.copy()
    illegal = ~legal[states, policy]
    policy[illegal] = np.argmax(legal[illegal], axis=1)
    tolerance = SWITCH_RTOL * max(1.0, float(np.abs(rewards).max(initial=0.0)) / max(1e-12, 1.0 - gamma))
    for _ in range(MAX_ROUNDS):
        values = policy_values(next_states[states, policy], rewards[states, policy], gamma, rounds)
        q = rewards + gamma * values[next_states]
        masked = np.where(legal, q, -np.inf)
        better = q[states, policy] < masked.max(axis=1) - tolerance
        if not better.any():
            break
        policy = np.where(better, masked.argmax(axis=1), policy)
    return q, np.where(legal, q, -np.inf).max(axis=1), policy
