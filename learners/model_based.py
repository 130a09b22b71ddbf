"""Optimistic model-based agent (R-max, with an optional MBIE-EB bonus): learns counts of
rewards and next states, and plans on the empirical model with unknown pairs valued at R_max forever.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any, ClassVar

import numpy as np

from learners.base import BONUS, DISCOUNT, SCALE, Agent, Checker, LearnerConfigError, check_int

# Dense (S, A, S + 1) tables; above this many entries (two such arrays of 8 bytes each, ~160 MB)
# a sparse model would be needed, so refuse rather than exhaust memory.
MAX_MODEL_ENTRIES = 10_000_000
# Policy iteration usually stops after a handful of rounds when warm-started; this only bounds
# pathological cycling caused by rounding.
MAX_POLICY_ROUNDS = 100


class OptimisticModelAgent(Agent):
    """R-max / MBIE-EB on an empirical model, planned by warm-started policy iteration.

    The agent counts N(s,a), the reward sum and N(s,a,s') (plus a virtual terminal state for
    ``terminated`` transitions, whose value is 0). A pair is *known* after ``known_visits`` visits.
    The optimistic plan values

    - unknown pairs as ``R_max / (1 - gamma)`` with ``R_max = reward_bound`` (R_max every step forever);
    - known pairs as ``r_hat + bonus_beta / sqrt(N) + gamma * sum_s' p_hat(s'|s,a) V(s')``,

    with ``V(s)`` the max over the legal actions of s (from the last mask seen there; a state never
    seen has every action assumed legal, hence unknown and optimistic). ``act`` is the argmax of this
    plan (ties at random): R-max explores only through optimism, with no epsilon.

    Planning cost: when a pair becomes known, or every ``replan_every`` decisions, the plan is solved
    exactly by policy iteration warm-started from the previous policy (a few linear solves of size S);
    every other update does one cheap value-iteration sweep warm-started from the previous values,
    which is all a stochastic model needs between replans.

    ``greedy_action`` / ``greedy_policy`` exploit what is known: they use a separate plan on the same
    model without the bonus and with unknown pairs valued *pessimistically* at ``-R_max / (1 - gamma)``,
    so a greedy policy keeps to learnt behaviour instead of heading for unexplored pairs. It is
    recomputed lazily, only when asked for after the model changed. ``q_values`` returns the
    optimistic plan (what the agent acts on).

    The model is dense: memory grows as S * A * S; more than 10 million entries is refused (a few
    thousand states with 4 actions). Planning cost per replan grows as S**3.

    Arguments (keyword-only; ``seed`` as for ``Agent``):
        reward_bound: R_max, an upper bound on the reward of one step, > 0. Default 1.0, right for
            0/1-reward tasks only; set it from the task, not from the rewards seen so far, which
            under-estimate it and stop exploration too early.
        gamma: discount in [0, 1). Default 0.99: a long horizon, so a continuing task's best cycle is not
            capped by discounting; planning, unlike TD learning, does not get slower with it.
        known_visits: m, visits after which a pair's estimate is trusted, >= 1. Default 1, right for
            (near-)deterministic moves; raise it for noisy rewards or transitions.
        bonus_beta: MBIE-EB bonus ``beta / sqrt(N)`` added to known pairs, >= 0. Default 0.0 (plain
            R-max), since with m = 1 on a deterministic task the bonus only delays exploitation.
        replan_every: decisions between exact replans when no pair becomes known, >= 1. Default 100:
            it bounds how stale the plan gets under changing estimates at about 1 % of the time budget.
    """

    name: ClassVar[str] = "rmax"
    _array_names: ClassVar[tuple[str, ...]] = (
        *Agent._array_names,
        "reward_sums",
        "transition_counts",
        "values",
        "policy",
        "exploit_q",
        "exploit_values",
        "exploit_policy",
    )
    _scalar_names: ClassVar[tuple[str, ...]] = (*Agent._scalar_names, "exploit_stale")
    _hyperparameter_checks: ClassVar[dict[str, Checker]] = {
        "reward_bound": SCALE,
        "gamma": DISCOUNT,
        "known_visits": partial(check_int, low=1),
        "bonus_beta": BONUS,
        "replan_every": partial(check_int, low=1),
    }

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        seed: int | None = None,
        reward_bound: float = 1.0,
        gamma: float = 0.99,
        known_visits: int = 1,
        bonus_beta: float = 0.0,
        replan_every: int = 100,
    ) -> None:
        super().__init__(n_states, n_actions, seed=seed)
        entries = self.n_states * self.n_actions * (self.n_states + 1)
        if entries > MAX_MODEL_ENTRIES:
            raise LearnerConfigError(
                f"n_states={self.n_states}, n_actions={self.n_actions} needs {entries:,} model entries, more "
                f"than the dense limit {MAX_MODEL_ENTRIES:,}; use fewer states (coarser buckets)"
            )
        self._set_hyperparameters(locals())
        shape = (self.n_states, self.n_actions)
        self._reward_sums = np.zeros(shape, dtype=np.float64)
        # Last column: the virtual terminal state reached by terminated transitions.
        self._transition_counts = np.zeros((*shape, self.n_states + 1), dtype=np.int64)
        self._q.fill(self.optimistic_value)
        self._values = np.full(self.n_states, self.optimistic_value)
        self._policy = np.zeros(self.n_states, dtype=np.int64)
        self._exploit_q = np.zeros(shape, dtype=np.float64)
        self._exploit_values = np.zeros(self.n_states, dtype=np.float64)
        self._exploit_policy = np.zeros(self.n_states, dtype=np.int64)
        self.exploit_stale = True
        self._after_load()

    def _resolve_hyperparameters(self, checked: dict[str, Any]) -> dict[str, Any]:
        optimistic_value = checked["reward_bound"] / (1.0 - checked["gamma"])
        if not math.isfinite(optimistic_value) or optimistic_value > 1e300:
            raise LearnerConfigError("reward_bound / (1 - gamma) overflows; use a smaller reward_bound or gamma")
        return checked

    @property
    def optimistic_value(self) -> float:
        """``R_max / (1 - gamma)``, the value of an unknown pair: R_max at every step forever."""
        return self.reward_bound / (1.0 - self.gamma)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """As `Agent.load_state_dict`, and the model's counts must add up: N(s,a) = sum over s' of N(s,a,s')."""
        self._check_transition_counts(state, exact=True)
        super().load_state_dict(state)

    def _after_load(self) -> None:
        # The empirical model is derived from the counts; it is rebuilt, not checkpointed.
        visited = np.maximum(self._counts, 1)
        self._p_hat = self._transition_counts / visited[:, :, None]
        self._r_hat = self._reward_sums / visited
        self._identity = np.eye(self.n_states)

    # ----- planning -----------------------------------------------------------------------------
    def _known(self) -> np.ndarray:
        return self._counts >= self.known_visits

    def _known_rewards(self, with_bonus: bool) -> np.ndarray:
        if with_bonus and self.bonus_beta > 0.0:
            return self._r_hat + self.bonus_beta / np.sqrt(np.maximum(self._counts, 1))
        return self._r_hat

    def _backup(self, values: np.ndarray, rewards: np.ndarray, known: np.ndarray, unknown_value: float) -> np.ndarray:
        continuation = self._p_hat[:, :, :-1] @ values  # the terminal column has value 0
        return np.where(known, rewards + self.gamma * continuation, unknown_value)

    def _state_values(self, q: np.ndarray) -> np.ndarray:
        return np.where(self._legal_masks != 0, q, -np.inf).max(axis=1)

    def _policy_iteration(
        self, policy: np.ndarray, unknown_value: float, with_bonus: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact plan (Q, V, policy) with unknown pairs worth ``unknown_value``, from ``policy``."""
        states = np.arange(self.n_states)
        legal = self._legal_masks != 0
        known = self._known()
        rewards = self._known_rewards(with_bonus)
        policy = policy.copy()
        illegal = ~legal[states, policy]
        policy[illegal] = np.argmax(legal[illegal], axis=1)
        tolerance = 1e-9 * max(1.0, abs(unknown_value))
        for _ in range(MAX_POLICY_ROUNDS):
            known_here = known[states, policy]
            # An unknown pair is an absorbing state worth unknown_value: a zero row in P_pi.
            transitions = self._p_hat[states, policy, :-1] * known_here[:, None]
            targets = np.where(known_here, rewards[states, policy], unknown_value)
            values = np.linalg.solve(self._identity - self.gamma * transitions, targets)
            q = self._backup(values, rewards, known, unknown_value)
            masked = np.where(legal, q, -np.inf)
            # Switch only on a clear improvement, so ties and rounding cannot make it cycle.
            better = q[states, policy] < masked.max(axis=1) - tolerance
            if not better.any():
                break
            policy = np.where(better, masked.argmax(axis=1), policy)
        return q, self._state_values(q), policy

    def _replan(self) -> None:
        self._q, self._values, self._policy = self._policy_iteration(
            self._policy, self.optimistic_value, with_bonus=True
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
                self._exploit_policy, -self.optimistic_value, with_bonus=False
            )
            self.exploit_stale = False
        return self._exploit_q

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        column = self.n_states if terminated else next_state
        self._counts[state, action] += 1
        self._reward_sums[state, action] += reward
        self._transition_counts[state, action, column] += 1
        count = int(self._counts[state, action])
        self._p_hat[state, action] = self._transition_counts[state, action] / count
        self._r_hat[state, action] = self._reward_sums[state, action] / count
        self.exploit_stale = True
        if count == self.known_visits or (self.decisions + 1) % self.replan_every == 0:
            self._replan()
        else:
            self._sweep()

    def exploration_level(self) -> float:
        """Fraction of legal pairs still unknown (states never seen count with all actions)."""
        legal = self._legal_masks != 0
        return float((legal & ~self._known()).sum() / legal.sum())
