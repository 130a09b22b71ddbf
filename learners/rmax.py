"""Optimistic model-based agent (R-max, with an optional MBIE-EB bonus): learns counts of
rewards and next states, and plans on the empirical model with unknown pairs valued at R_max forever.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from learners.base import Agent
from learners.planning import policy_iteration, row_max, sparse_policy_iteration
from learners.settings import BONUS, DISCOUNT, POSITIVE_COUNT, SCALE, LearnerConfigError, Settings, setting
from learners.transitions import TERMINAL, TRANSITION_ARRAYS, SparseTransitions


@dataclasses.dataclass(frozen=True)
class RMaxSettings(Settings):
    """The hyperparameters of `RMax`."""

    reward_bound: float = setting(
        1.0,
        SCALE,
        "R_max, an upper bound on the reward of one step, > 0.",
        "Default 1.0, right for 0/1-reward tasks only; set it from the task, not from the rewards seen so far, which "
        "under-estimate it and stop exploration too early.",
    )
    gamma: float = setting(
        0.99,
        DISCOUNT,
        "discount in [0, 1).",
        "Default 0.99: a long horizon, so a continuing task's best cycle is not capped by discounting; planning, "
        "unlike TD learning, does not get slower with it.",
    )
    known_visits: int = setting(
        1,
        POSITIVE_COUNT,
        "m, visits after which a pair's estimate is trusted, >= 1.",
        "Default 1, right for (near-)deterministic moves; raise it for noisy rewards or transitions.",
    )
    bonus_beta: float = setting(
        0.0,
        BONUS,
        "MBIE-EB bonus beta / sqrt(N) added to known pairs, >= 0.",
        "Default 0.0 (plain R-max), since with m = 1 on a deterministic task the bonus only delays exploitation.",
    )
    replan_every: int = setting(
        100,
        POSITIVE_COUNT,
        "decisions between exact replans when no pair becomes known, >= 1.",
        "Default 100: it bounds how stale the plan gets under changing estimates at about 1 % of the time budget.",
    )

    def _resolve(self) -> None:
        if not math.isfinite(self.optimistic_value) or self.optimistic_value > 1e300:
            raise LearnerConfigError("reward_bound / (1 - gamma) overflows; use a smaller reward_bound or gamma")

    @property
    def optimistic_value(self) -> float:
        """``R_max / (1 - gamma)``, the value of an unknown pair: R_max at every step forever."""
        return self.reward_bound / (1.0 - self.gamma)


class RMax(SparseTransitions, Agent):
    """R-max / MBIE-EB on an empirical model, planned by warm-started policy iteration.

    The agent counts N(s,a), the reward sum and N(s,a,s') (a terminated transition's next state is a virtual
    terminal state, worth 0), the last sparsely (``learners.transitions``: one entry per (s, a, s') seen). A pair
    is *known* after ``known_visits`` visits. The optimistic plan values

    - unknown pairs as ``R_max / (1 - gamma)`` with ``R_max = reward_bound`` (R_max every step forever);
    - known pairs as ``r_hat + bonus_beta / sqrt(N) + gamma * sum_s' p_hat(s'|s,a) V(s')``,

    with ``V(s)`` the max over the legal actions of s (from the last mask seen there; a state never
    seen has every action assumed legal, hence unknown and optimistic). ``act`` is the argmax of this
    plan (ties at random): R-max explores only through optimism, with no epsilon.

    Planning cost: when a pair becomes known, or every ``replan_every`` decisions, the plan is solved
    exactly by policy iteration warm-started from the previous policy (``learners.planning``); every other
    update does one cheap value-iteration sweep warm-started from the previous values, which is all a
    stochastic model needs between replans. While every known pair has one next state (a deterministic task)
    a policy is evaluated by pointer doubling; once some pair has several, the states whose move is stochastic
    get a linear solve of their own (dense up to 1,024 of them, iterative beyond). Memory and time per round
    are O(S·A) plus the entries seen: no S x S matrix.

    ``greedy_action`` / ``greedy_policy`` exploit what is known: they use a separate plan on the same
    model without the bonus and with unknown pairs valued *pessimistically* at ``-R_max / (1 - gamma)``,
    so a greedy policy keeps to learnt behaviour instead of heading for unexplored pairs. It is
    recomputed lazily, only when asked for after the model changed. ``q_values`` returns the
    optimistic plan (what the agent acts on).

    Hyperparameters: `RMaxSettings`.
    """

    name: ClassVar[str] = "rmax"
    _array_names: ClassVar[tuple[str, ...]] = (
        *Agent._array_names,
        "reward_sums",
        *TRANSITION_ARRAYS,
        "values",
        "policy",
        "exploit_q",
        "exploit_values",
        "exploit_policy",
    )
    _scalar_names: ClassVar[tuple[str, ...]] = (*Agent._scalar_names, "exploit_stale")
    settings_class: ClassVar[type[RMaxSettings]] = RMaxSettings
    settings: RMaxSettings

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:
        shape = (self.n_states, self.n_actions)
        self._reward_sums = np.zeros(shape, dtype=np.float64)
        self._reset_transitions()
        self._q.fill(self.optimistic_value)
        self._values = np.full(self.n_states, self.optimistic_value)
        self._policy = np.zeros(self.n_states, dtype=np.int64)
        self._exploit_q = np.zeros(shape, dtype=np.float64)
        self._exploit_values = np.zeros(self.n_states, dtype=np.float64)
        self._exploit_policy = np.zeros(self.n_states, dtype=np.int64)
        self.exploit_stale = True

    @property
    def optimistic_value(self) -> float:
        """``R_max / (1 - gamma)``, the value of an unknown pair: R_max at every step forever."""
        return self.settings.optimistic_value

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """As `Agent.load_state_dict`, and the sparse counts must be well formed and add up: N(s,a) = sum over
        s' of N(s,a,s')."""
        self._check_transitions(state, exact=True)
        super().load_state_dict(state)

    def _after_load(self) -> None:
        # The empirical rewards and the counts' lookup keys are derived, not checkpointed.
        self._r_hat = self._reward_sums / np.maximum(self._counts, 1)
        self._index_transitions()

    # ----- planning -----------------------------------------------------------------------------
    def _known(self) -> np.ndarray:
        return self._counts >= self.settings.known_visits

    def _known_rewards(self, with_bonus: bool) -> np.ndarray:
        if with_bonus and self.settings.bonus_beta > 0.0:
            return self._r_hat + self.settings.bonus_beta / np.sqrt(np.maximum(self._counts, 1))
        return self._r_hat

    def _known_outcomes(self, known: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pairs, next states, probabilities) of the known pairs' entries, terminal ones included."""
        pairs, next_states, counts = self._transition_pairs, self._transition_next_states, self._transition_counts
        kept = known.reshape(-1)[pairs]
        pairs, next_states = pairs[kept], next_states[kept]
        return pairs, next_states, counts[kept] / self._counts.reshape(-1)[pairs]

    def _backup(self, values: np.ndarray, rewards: np.ndarray, known: np.ndarray, unknown_value: float) -> np.ndarray:
        pairs, next_states, probabilities = self._known_outcomes(known)
        going_on = next_states != TERMINAL  # the terminal state is worth 0
        continuation = np.bincount(
            pairs[going_on],
            weights=probabilities[going_on] * values[next_states[going_on]],
            minlength=self.n_states * self.n_actions,
        ).reshape(self.n_states, self.n_actions)
        return np.where(known, rewards + self.settings.gamma * continuation, unknown_value)

    def _state_values(self, q: np.ndarray) -> np.ndarray:
        return row_max(np.where(self._legal_masks != 0, q, -np.inf))

    def _policy_iteration(
        self, policy: np.ndarray, values: np.ndarray, unknown_value: float, with_bonus: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact plan (Q, V, policy) with unknown pairs worth ``unknown_value``, from ``policy`` (and ``values``)."""
        legal = self._legal_masks != 0
        known = self._known()
        rewards = self._known_rewards(with_bonus)
        pairs, next_states, probabilities = self._known_outcomes(known)
        if pairs.size == np.count_nonzero(known):  # one entry per known pair: a deterministic model
            q, policy = self._deterministic_plan(policy, values, rewards, known, pairs, next_states, unknown_value)
        else:  # an unknown pair has no outcome: it is worth its reward, unknown_value, alone
            going_on = next_states != TERMINAL
            q, _, policy = sparse_policy_iteration(
                np.where(known, rewards, unknown_value),
                pairs[going_on],
                next_states[going_on],
                probabilities[going_on],
                legal,
                self.settings.gamma,
                policy,
                values,
            )
        q = np.where(known, q, unknown_value)  # exactly, whatever the rounding of the plan
        return q, self._state_values(q), policy

    def _deterministic_plan(
        self,
        policy: np.ndarray,
        values: np.ndarray,
        rewards: np.ndarray,
        known: np.ndarray,
        pairs: np.ndarray,
        next_states: np.ndarray,
        unknown_value: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(Q, policy) by `policy_iteration` on the model plus two virtual states: the terminal one (reward 0
        forever) and an unknown one, where every unknown pair leads, earning ``unknown_value * (1 - gamma)``
        at every step, so that an unknown pair is worth ``unknown_value``; ``values`` (the last plan's) warm-start
        it with ``policy``."""
        terminal, unknown = self.n_states, self.n_states + 1
        unknown_reward = unknown_value * (1.0 - self.settings.gamma)
        successors = np.full((self.n_states + 2, self.n_actions), unknown, dtype=np.int64)
        successors[terminal] = terminal
        successors[: self.n_states].reshape(-1)[pairs] = np.where(next_states == TERMINAL, terminal, next_states)
        model_rewards = np.empty((self.n_states + 2, self.n_actions))
        model_rewards[: self.n_states] = np.where(known, rewards, unknown_reward)
        model_rewards[terminal], model_rewards[unknown] = 0.0, unknown_reward
        legal = np.zeros((self.n_states + 2, self.n_actions), dtype=bool)
        legal[: self.n_states] = self._legal_masks != 0
        legal[self.n_states :, 0] = True  # the virtual states' one move
        q, _, policy = policy_iteration(
            model_rewards,
            successors,
            legal,
            self.settings.gamma,
            np.concatenate([policy, [0, 0]]),
            np.concatenate([values, [0.0, unknown_value]]),
        )
        return q[: self.n_states], policy[: self.n_states]

    def _replan(self) -> None:
        self._q, self._values, self._policy = self._policy_iteration(
            self._policy, self._values, self.optimistic_value, with_bonus=True
        )

    def _sweep(self) -> None:
        self._q = self._backup(self._values, self._known_rewards(True), self._known(), self.optimistic_value)
        self._values = self._state_values(self._q)

    # ----- Agent hooks --------------------------------------------------------------------------
    def _choose(self, state: int, legal: np.ndarray) -> int:
        return self._argmax(self._q[state], legal)

    def _greedy_table(self) -> np.ndarray:
        if self.exploit_stale:
            self._exploit_q, self._exploit_values, self._exploit_policy = self._policy_iteration(
                self._exploit_policy, self._exploit_values, -self.optimistic_value, with_bonus=False
            )
            self.exploit_stale = False
        return self._exploit_q

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        self._counts[state, action] += 1
        self._reward_sums[state, action] += reward
        self._count_transition(state * self.n_actions + action, TERMINAL if terminated else next_state)
        count = int(self._counts[state, action])
        self._r_hat[state, action] = self._reward_sums[state, action] / count
        self.exploit_stale = True
        if count == self.settings.known_visits or (self.decisions + 1) % self.settings.replan_every == 0:
            self._replan()
        else:
            self._sweep()

    def exploration_level(self) -> float:
        """Fraction of legal pairs still unknown (states never seen count with all actions)."""
        legal = self._legal_masks != 0
        return float((legal & ~self._known()).sum() / legal.sum())
