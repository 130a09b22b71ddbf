"""The optimal-gait oracle: the discretised crawler's model measured from continuous motion, and its best cycle.

`walk_model` drives the robot on a long exploratory walk and keeps per-(state, action) reward statistics and
next-state counts; `max_mean_cycle` finds the cycle of maximum mean reward (Karp's algorithm).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from crawler.env import CrawlerEnv


@dataclass
class WalkModel:
    """Statistics of (state, action) pairs gathered along one continuous walk.

    Attributes:
        visits: (S, A) number of times each pair was taken.
        reward_sum, reward_sq_sum: (S, A) sums of reward and squared reward (metres, metres²).
        next_counts: (S, A, S) how often each pair led to each next state.
        legal: (S, A) int8 action masks of the environment.
    """

    visits: np.ndarray
    reward_sum: np.ndarray
    reward_sq_sum: np.ndarray
    next_counts: np.ndarray
    legal: np.ndarray

    @classmethod
    def empty(cls, n_states: int, n_actions: int, legal: np.ndarray) -> WalkModel:
        return cls(
            visits=np.zeros((n_states, n_actions), dtype=np.int64),
            reward_sum=np.zeros((n_states, n_actions)),
            reward_sq_sum=np.zeros((n_states, n_actions)),
            next_counts=np.zeros((n_states, n_actions, n_states), dtype=np.int64),
            legal=legal.copy(),
        )

    def add(self, state: int, action: int, reward: float, next_state: int) -> None:
        self.visits[state, action] += 1
        self.reward_sum[state, action] += reward
        self.reward_sq_sum[state, action] += reward * reward
        self.next_counts[state, action, next_state] += 1

    def mean_reward(self) -> np.ndarray:
        """(S, A) mean reward per pair; NaN where never visited."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.visits > 0, self.reward_sum / self.visits, np.nan)

    def reward_spread(self, min_visits: int = 3) -> np.ndarray:
        """(S, A) standard deviation of a pair's reward across its visits; NaN below `min_visits`."""
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = self.reward_sum / self.visits
            var = np.maximum(self.reward_sq_sum / self.visits - mean**2, 0.0)
        return np.where(self.visits >= min_visits, np.sqrt(var), np.nan)

    def next_state_purity(self, min_visits: int = 3) -> np.ndarray:
        """(S, A) fraction of visits that went to the pair's most common next state; NaN below `min_visits`."""
        with np.errstate(invalid="ignore", divide="ignore"):
            purity = self.next_counts.max(axis=2) / self.visits
        return np.where(self.visits >= min_visits, purity, np.nan)

    def most_likely_next(self) -> np.ndarray:
        """(S, A) most common next state of each pair (-1 where never visited)."""
        return np.where(self.visits > 0, self.next_counts.argmax(axis=2), -1)


def walk_model(env: CrawlerEnv, decisions: int, seed: int) -> WalkModel:
    """Random walk over legal actions for `decisions` steps from the middle state, as one continuous motion.

    Pairs the walk has not tried by the end are then tried from a settled reset into their state, so the
    model covers every legal pair.
    """
    rng = np.random.default_rng(seed)
    model = WalkModel.empty(env.n_states, 4, env.action_masks)
    state, info = env.reset(seed=seed)
    for _ in range(decisions):
        action = int(rng.choice(np.flatnonzero(info["action_mask"])))
        next_state, reward, _, _, info = env.step(action)
        if not info["diverged"]:
            model.add(state, action, reward, next_state)
        state = next_state
    for state, action in np.argwhere((model.visits == 0) & (env.action_masks == 1)):
        arm_bucket, hand_bucket = env.buckets(state)
        env.reset(options={"arm_bucket": arm_bucket, "hand_bucket": hand_bucket})
        next_state, reward, _, _, info = env.step(int(action))
        if not info["diverged"]:
            model.add(int(state), int(action), reward, next_state)
    return model


def max_mean_cycle(weights: np.ndarray) -> tuple[float, list[int]]:
    """Karp's algorithm on a dense graph: the cycle of maximum mean edge weight and its states.

    `weights[u, v]` is the weight of edge u → v, -inf where there is none. Returns (mean, [s0, s1, ..., s0]).
    """
    n = weights.shape[0]
    best_to = np.full((n + 1, n), -np.inf)  # best_to[k, v]: heaviest walk of exactly k edges ending in v
    best_to[0] = 0.0
    parent = np.zeros((n + 1, n), dtype=np.int64)
    for k in range(1, n + 1):
        candidates = best_to[k - 1][:, None] + weights
        parent[k] = candidates.argmax(axis=0)
        best_to[k] = candidates[parent[k], np.arange(n)]
    with np.errstate(invalid="ignore"):
        ratios = (best_to[n][None, :] - best_to[:n]) / (n - np.arange(n))[:, None]
    ratios[:, ~np.isfinite(best_to[n])] = np.inf  # v not reachable by n edges: no cycle through its walk
    ratios[~np.isfinite(ratios)] = np.inf
    value_of = ratios.min(axis=0)
    value_of[~np.isfinite(best_to[n])] = -np.inf
    end = int(np.argmax(value_of))
    if not np.isfinite(value_of[end]):
        raise ValueError("the graph has no cycle")
    # The heaviest n-edge walk into `end` contains a maximum-mean cycle; walk it back and cut the first repeat.
    walk = [end]
    for k in range(n, 0, -1):
        walk.append(int(parent[k, walk[-1]]))
    walk.reverse()
    first_seen: dict[int, int] = {}
    for position, state in enumerate(walk):
        if state in first_seen:
            cycle = walk[first_seen[state] : position + 1]
            break
        first_seen[state] = position
    mean = float(np.mean([weights[u, v] for u, v in itertools.pairwise(cycle)]))
    return mean, cycle
