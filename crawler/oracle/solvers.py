"""Solvers for the oracle's deterministic model: Karp's maximum-mean cycle, the k best cycles, relative value
iteration (average reward) and discounted value iteration.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

from crawler.oracle.model import DeterministicModel


def max_mean_cycle(weights: np.ndarray) -> tuple[float, list[int]]:
    """Karp's algorithm on a dense graph: the cycle of maximum mean edge weight and its states.

    `weights[u, v]` is the weight of edge u → v, -inf where there is none. Returns (mean, [s0, s1, ..., s0]).
    Raises ValueError if the graph has no cycle.
    """
    n = weights.shape[0]
    states = np.arange(n)
    # Predecessor lists padded to the largest in-degree (4 for bucket moves): each round costs O(n · degree).
    has_edge = np.isfinite(weights)
    degree = max(1, int(has_edge.sum(axis=0).max()))
    predecessors = np.argsort(~has_edge, axis=0, kind="stable")[:degree].T  # (n, degree), real edges first
    predecessor_weights = weights[predecessors, states[:, None]]  # -inf in the padding
    best_to = np.full((n + 1, n), -np.inf)  # best_to[k, v]: heaviest walk of exactly k edges ending in v
    best_to[0] = 0.0  # walks may start anywhere (a virtual source joined to every state)
    parent = np.zeros((n + 1, n), dtype=np.int64)
    for k in range(1, n + 1):
        candidates = best_to[k - 1][predecessors] + predecessor_weights
        choice = candidates.argmax(axis=1)
        parent[k] = predecessors[states, choice]
        best_to[k] = candidates[states, choice]
    reachable = np.isfinite(best_to[n])
    if not reachable.any():
        raise ValueError("the graph has no cycle")
    with np.errstate(invalid="ignore"):
        ratios = (best_to[n][None, :] - best_to[:n]) / (n - np.arange(n))[:, None]
    ratios[~np.isfinite(ratios)] = np.inf  # no k-edge walk into v: that k puts no bound on v
    value_of = np.where(reachable, ratios.min(axis=0), -np.inf)
    end = int(np.argmax(value_of))
    # The heaviest n-edge walk into the best `end` is made of maximum-mean cycles plus a path; in exact
    # arithmetic every cycle on it is optimal, so take the best of them (robust to rounding).
    walk = [end]
    for k in range(n, 0, -1):
        walk.append(int(parent[k, walk[-1]]))
    walk.reverse()
    best_mean, best_cycle = -math.inf, [end, end]
    open_positions: dict[int, int] = {}
    stack: list[int] = []
    for state in walk:
        if state in open_positions:
            start = open_positions[state]
            cycle = [*stack[start:], state]
            mean = float(np.mean([weights[u, v] for u, v in itertools.pairwise(cycle)]))
            if mean > best_mean:
                best_mean, best_cycle = mean, cycle
            for dropped in stack[start + 1 :]:
                del open_positions[dropped]
            del stack[start + 1 :]
        else:
            open_positions[state] = len(stack)
            stack.append(state)
    return best_mean, best_cycle


def best_cycles(weights: np.ndarray, count: int, max_expansions: int = 400) -> list[tuple[float, list[int]]]:
    """The `count` distinct simple cycles of highest mean, best first, each as (mean, [s0, ..., s0]).

    Best-first search over subgraphs: a node is the graph with a set of edges removed, valued by its Karp
    cycle. Every cycle of a node's graph other than the node's own cycle misses one of that cycle's edges,
    so the children (one per edge, removed) cover all of them; children never beat their parent, so cycles
    leave the queue in order of mean. Subgraphs overlap, so a cycle can come out again: it is skipped, but
    its node is still expanded to keep the cover complete. A child waits in the queue at its parent's mean
    and runs Karp only when it reaches the front, so branches that never get near the top cost nothing.
    `max_expansions` bounds the work.
    """
    found: list[tuple[float, list[int]]] = []
    seen_cycles: set[frozenset[tuple[int, int]]] = set()
    seen_removals: set[frozenset[tuple[int, int]]] = set()
    tie_breaker = itertools.count()
    # (-mean or -bound, tie, removed edges, its Karp cycle or None while only bounded by its parent)
    queue: list[tuple[float, int, frozenset[tuple[int, int]], list[int] | None]] = [
        (-math.inf, next(tie_breaker), frozenset(), None)
    ]
    seen_removals.add(frozenset())
    expansions = 0
    while queue and len(found) < count and expansions < max_expansions:
        negative_mean, _, removed, cycle = heapq.heappop(queue)
        if cycle is None:
            subgraph = weights.copy()
            for u, v in removed:
                subgraph[u, v] = -np.inf
            try:
                mean, cycle = max_mean_cycle(subgraph)
            except ValueError:
                continue
            heapq.heappush(queue, (-mean, next(tie_breaker), removed, cycle))
            continue
        expansions += 1
        edges = list(itertools.pairwise(cycle))
        key = frozenset(edges)
        if key not in seen_cycles:
            seen_cycles.add(key)
            found.append((-negative_mean, cycle))
        for edge in edges:
            child = removed | {edge}
            if child not in seen_removals:
                seen_removals.add(child)
                heapq.heappush(queue, (negative_mean, next(tie_breaker), child, None))
    return found


@dataclass(frozen=True)
class RviResult:
    gain: float  # metres per decision
    iterations: int
    converged: bool


def relative_value_iteration(
    model: DeterministicModel, tau: float = 0.5, tolerance: float = 1e-12, max_iterations: int = 200_000
) -> RviResult:
    """Average-reward optimum of the deterministic model by relative value iteration.

    Bucket moves make the graph bipartite (every cycle has even length), so plain RVI would oscillate; the
    aperiodicity transform P → τP + (1 − τ)I keeps the gain and makes it converge. The gain lies between the
    smallest and largest change of the values in one iteration; we stop when those agree within `tolerance`.
    """
    reward, next_state = model.reward, model.next_state
    values = np.zeros(model.n_states)
    low, high = -math.inf, math.inf
    for iteration in range(1, max_iterations + 1):
        updated = (reward + tau * values[next_state]).max(axis=1) + (1.0 - tau) * values
        change = updated - values
        low, high = float(change.min()), float(change.max())
        values = updated - updated[0]  # relative to one state, so the values stay bounded
        if high - low < tolerance:
            return RviResult((low + high) / 2, iteration, True)
    return RviResult((low + high) / 2, max_iterations, False)


def discounted_policy(model: DeterministicModel, gamma: float, tolerance: float = 1e-13) -> np.ndarray:
    """Greedy policy (S,) of value iteration with discount `gamma` on the deterministic model."""
    reward, next_state = model.reward, model.next_state
    values = np.zeros(model.n_states)
    # Converged once the change shrinks below tolerance; the iteration contracts by gamma each step.
    for _ in range(int(math.log(tolerance) / math.log(gamma)) + 100):
        updated = (reward + gamma * values[next_state]).max(axis=1)
        done = np.abs(updated - values).max() < tolerance
        values = updated
        if done:
            break
    return np.argmax(reward + gamma * values[next_state], axis=1)


def follow_policy(model: DeterministicModel, policy: np.ndarray, start: int) -> tuple[list[int], list[int]]:
    """Follow `policy` in the model from `start` until a state repeats: (transient states, cycle states)."""
    path: list[int] = []
    position: dict[int, int] = {}
    state = start
    while state not in position:
        position[state] = len(path)
        path.append(state)
        state = int(model.next_state[state, policy[state]])
    return path[: position[state]], path[position[state] :]
