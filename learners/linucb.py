"""Optimism in feature space (LinUCB's confidence bound inside R-max's planning): a ridge model of the reward
on φ(s, a) predicts every untried pair, an elliptical bonus β·σ(s, a) makes the prediction optimistic where
the features are unseen, a tried pair's own sample mean replaces the prediction, and the agent plans on that
model for the long run.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from learners.base import Agent
from learners.feature_agent import FeatureAgent, FeatureSettings, check_move_model
from learners.planning import policy_iteration
from learners.settings import BONUS, DISCOUNT, POSITIVE_COUNT, SCALE, LearnerConfigError, positive, setting

# Features count as sparse, and products go through their nonzero entries, when no pair has more than a
# 1 / SPARSE_SHARE of them nonzero (the default set has at most 10 of 232).
SPARSE_SHARE = 4


@dataclasses.dataclass(frozen=True)
class LinUCBSettings(FeatureSettings):
    """The hyperparameters of `LinUCB`."""

    reward_bound: float = setting(
        1.0,
        SCALE,
        "R_max, an upper bound on the reward of one step, > 0; it caps every optimistic reward and scales the bonus.",
        "Default 1.0, right for 0/1 rewards only; set it from the task.",
    )
    gamma: float = setting(
        0.99,
        DISCOUNT,
        "discount in [0, 1) of the plan.",
        "Default 0.99: a horizon of 100 decisions, long enough that a gait's cycle is not capped by discounting.",
    )
    beta: float = setting(
        0.3,
        BONUS,
        "width of the confidence bound in units of R_max, >= 0. 0 trusts the ridge prediction outright; large values "
        "make every untried pair worth R_max (plain R-max).",
        "Default 0.3, the best of 0.1-1.0 on the crawler's tuning seeds 100-105 at 17 x 25 buckets (docs/learners.md).",
    )
    ridge: float = setting(
        1.0,
        positive(1e12),
        "the ridge penalty λ of Λ = λ·I + Σ φφᵀ, > 0.",
        "Default 1.0: features of order one, so a single tried pair already halves the bound along its own direction.",
    )
    prior_noise: float = setting(
        0.1,
        BONUS,
        "spread of the prior weights θ₀ ~ N(0, (prior_noise · R_max)²) the fit shrinks towards, in units of "
        "R_max, >= 0.",
        "Default 0.1. The seed draws θ₀ (a randomised prior, Osband et al. 2018): on a deterministic task an agent "
        "without one explores the same way whatever its seed, so seeds would measure nothing; with it they sample the "
        "agent's first beliefs, which the data then overrides.",
    )
    replan_every: int = setting(
        10,
        POSITIVE_COUNT,
        "decisions between re-plans when no pair is tried for the first time, >= 1 (a first try always re-plans: the "
        "model's shape changed).",
        "Default 10: a tried pair's mean moves little per sample, and planning is most of the agent's cost.",
    )


class LinUCB(FeatureAgent):
    """R-max whose optimism is bounded by what the features already tell: LinUCB rewards, planned ahead.

    The model the agent plans on, per legal pair (s, a):

    - reward: the pair's sample mean once tried; before that the ridge prediction plus its confidence bound,
      ``min(R_max, φ·θ + beta · R_max · sqrt(φᵀ Λ⁻¹ φ))``, with ``Λ = ridge · I + Σ φ φᵀ`` over the tried
      pairs (each once) and θ the ridge fit of their sample means, shrunk towards seeded prior weights θ₀
      (LinUCB, Li et al. 2010; LSVI-UCB, Jin et al. 2020). The bonus is large exactly where the pair's
      features point in directions no tried pair has covered: the agent is drawn to activate features it has
      not seen activated.
    - next state: the one seen once tried (moves are taken as deterministic: the latest seen counts, and
      ``move_surprises`` counts the times a pair's next state changed); before that ``move_model``'s prediction
      from the task, else the pair itself, so an unpredictable untried pair is worth its bound forever as in
      R-max.

    ``act`` is the argmax of the plan's Q (ties at random) at discount ``gamma``, re-planned exactly (after a
    pair's first try, else every ``replan_every`` decisions) by policy iteration warm-started from the last
    plan (``learners.planning``: pointer doubling, O(S·A) memory and time per round). Greedy actions plan on
    the tried pairs alone, untried ones valued at ``-R_max`` forever, so the exploited gait is one the agent has
    run, not one it imagines.

    The ridge weights θ are ``weights()``; ``feature_counts`` counts the tried pairs each feature is active in.
    Memory is O(S·A·d) for the features and O(d²) for Λ⁻¹; an update costs O(S·A·d) when a pair is first
    tried (a rank-one update of every pair's σ) and O(d²) after.

    Hyperparameters: `LinUCBSettings`.
    """

    name: ClassVar[str] = "linucb"
    uses_move_model: ClassVar[bool] = True
    _array_names: ClassVar[tuple[str, ...]] = (
        *FeatureAgent._array_names,
        "reward_sums",
        "next_states",
        "terminal_moves",
        "predicted_next_states",
        "inverse_gram",
        "target_sums",
        "prior_weights",
        "policy",
        "plan_values",
        "exploit_policy",
    )
    _scalar_names: ClassVar[tuple[str, ...]] = (*FeatureAgent._scalar_names, "move_surprises")
    settings_class: ClassVar[type[LinUCBSettings]] = LinUCBSettings
    settings: LinUCBSettings

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:
        self._predicted_next_states = check_move_model(move_model, self.n_states, self.n_actions)
        shape = (self.n_states, self.n_actions)
        self._reward_sums = np.zeros(shape, dtype=np.float64)
        self._next_states = np.full(shape, -1, dtype=np.int64)
        self._terminal_moves = np.zeros(shape, dtype=np.int64)  # 1 where the pair's last move ended the episode
        self._policy = np.zeros(self.n_states, dtype=np.int64)
        self._plan_values = np.zeros(self.n_states, dtype=np.float64)  # the last plan's V: the next one's start
        self._exploit_policy = np.zeros(self.n_states, dtype=np.int64)
        self.move_surprises = 0
        super()._build(features, move_model)
        n_features = self._features.shape[2]
        self._inverse_gram = np.eye(n_features) / self.settings.ridge
        self._target_sums = np.zeros(n_features, dtype=np.float64)
        # The seed draws the agent's prior belief: the ridge shrinks towards these weights, not towards 0.
        settings = self.settings
        self._prior_weights = self.rng.normal(0.0, settings.prior_noise * settings.reward_bound, n_features)

    def _after_load(self) -> None:
        super()._after_load()
        # Derived from the checkpointed state: the features' nonzero entries, every pair's width and the ridge fit.
        flat = self._features.reshape(-1, self._features.shape[2])
        per_pair = int((flat != 0).sum(axis=1).max())
        self._sparse = per_pair * SPARSE_SHARE <= flat.shape[1]
        if self._sparse:  # each pair's nonzero features, padded with zeros to a common count
            order = np.argsort(flat == 0, axis=1, kind="stable")[:, :per_pair]
            self._nonzero_index = order
            self._nonzero_value = np.take_along_axis(flat, order, axis=1)
        variances = ((flat @ self._inverse_gram) * flat).sum(axis=1)
        self._widths = np.sqrt(np.maximum(variances, 0.0)).reshape(self.n_states, self.n_actions)
        self._self_loops = np.broadcast_to(np.arange(self.n_states)[:, None], (self.n_states, self.n_actions))
        self._weights = self._fit()
        self._q_stale = True
        self._exploit_stale = True

    def _start(self) -> None:
        self._plan(warm=False)  # a fresh agent's first plan: it has none to start from

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """As `FeatureAgent.load_state_dict`, then the plan the agent acts on (its Q is not checkpointed) rebuilt,
        warm-started from the checkpoint's last plan (its values and policy). Its Λ⁻¹ must be symmetric positive
        definite, as every ridge-regularised inverse Gram matrix is: otherwise a width is NaN or a bound negative."""
        arrays = state.get("arrays") if isinstance(state, Mapping) else None
        if isinstance(arrays, dict) and "inverse_gram" in arrays:
            check_inverse_gram(arrays["inverse_gram"])
        super().load_state_dict(state)
        self._plan()

    def warm_start(self, source: Agent) -> None:
        """Start from ``source``'s posterior, a LinUCB on another grid of the same task with the same feature set:
        its Λ⁻¹, its prior and its fit's targets become this agent's, the rewards rescaled by the ratio of the
        two reward bounds (a bucket move on a finer grid carries the body less far). Its tried pairs are not
        carried (they are the other grid's), so every pair here starts untried, at its narrowed bound."""
        if not isinstance(source, LinUCB):
            raise LearnerConfigError(f"agent {self.name!r} starts warm only from a {self.name!r}, not {source.name!r}")
        if source.settings.feature_set != self.settings.feature_set or source._features.shape[2] != len(self._weights):
            raise LearnerConfigError(
                f"agent {self.name!r} starts warm only from the same features: the source has "
                f"{source.settings.feature_set!r} ({source._features.shape[2]}), this agent "
                f"{self.settings.feature_set!r} ({len(self._weights)})"
            )
        scale = self.settings.reward_bound / source.settings.reward_bound
        self._inverse_gram = source._inverse_gram.copy()
        self._target_sums = source._target_sums * scale
        self._prior_weights = source._prior_weights * scale
        self._after_load()
        self._plan(warm=False)

    def _fit(self) -> np.ndarray:
        """θ = Λ⁻¹ (Σ φ·mean + ridge · θ₀): the ridge fit of the tried pairs' means, shrunk towards the prior."""
        return self._inverse_gram @ (self._target_sums + self.settings.ridge * self._prior_weights)

    def _project(self, vector: np.ndarray) -> np.ndarray:
        """φ(s, a) · vector for every pair, (n_states, n_actions): through the nonzero entries when features are
        sparse (tiles and per-action blocks have a few per pair), which is most of an update's cost otherwise."""
        if self._sparse:
            flat = (self._nonzero_value * vector[self._nonzero_index]).sum(axis=1)
            return flat.reshape(self.n_states, self.n_actions)
        return self._features @ vector

    def _refresh(self) -> None:
        if self._q_stale:
            self._q = self._project(self._weights)
            self._q_stale = False

    # ----- the model ---------------------------------------------------------------------------
    def _tried(self) -> np.ndarray:
        return self._counts > 0

    def optimistic_rewards(self) -> np.ndarray:
        """(n_states, n_actions) rewards the agent plans on: sample means where tried, else the upper bound."""
        self._refresh()
        bound = np.minimum(
            self._q + self.settings.beta * self.settings.reward_bound * self._widths, self.settings.reward_bound
        )
        tried = self._tried()
        return np.where(tried, self._reward_sums / np.maximum(self._counts, 1), bound)

    def _model_next_states(self, untried_next: np.ndarray) -> np.ndarray:
        """Next states to plan on; a move that ended the episode leads to the virtual state n_states, worth 0."""
        seen = np.where(self._terminal_moves != 0, self.n_states, self._next_states)
        return np.where(self._tried(), seen, untried_next)

    def _solve(
        self, rewards: np.ndarray, next_states: np.ndarray, policy: np.ndarray, values: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`policy_iteration` on the model plus the virtual terminal state (reward 0 forever), which is dropped
        from what it returns."""
        if self._terminal_moves.any():
            rewards = np.vstack([rewards, np.zeros(self.n_actions)])
            next_states = np.vstack([next_states, np.full(self.n_actions, self.n_states)])
            legal = np.vstack([self._legal_masks != 0, np.ones(self.n_actions, dtype=bool)])
            policy = np.append(policy, 0)
            values = None if values is None else np.append(values, 0.0)
            q, best, policy = policy_iteration(rewards, next_states, legal, self.settings.gamma, policy, values)
            return q[:-1], best[:-1], policy[:-1]
        return policy_iteration(rewards, next_states, self._legal_masks != 0, self.settings.gamma, policy, values)

    def _plan(self, warm: bool = True) -> None:
        predicted = self._predicted_next_states
        untried_next = np.where(predicted >= 0, predicted, self._self_loops)
        rewards, next_states = self.optimistic_rewards(), self._model_next_states(untried_next)
        q, values, self._policy = self._solve(rewards, next_states, self._policy, self._plan_values if warm else None)
        self._plan_q, self._plan_values = q, values

    def _exploit_table(self) -> np.ndarray:
        if self._exploit_stale:
            tried = self._tried()
            rewards = np.where(tried, self._reward_sums / np.maximum(self._counts, 1), -self.settings.reward_bound)
            next_states = self._model_next_states(self._self_loops)
            q, _, self._exploit_policy = self._solve(rewards, next_states, self._exploit_policy, None)
            self._exploit_q = q
            self._exploit_stale = False
        return self._exploit_q

    # ----- Agent hooks --------------------------------------------------------------------------
    def _choose(self, state: int, legal: np.ndarray) -> int:
        return self._argmax(self._plan_q[state], legal)

    def _greedy_table(self) -> np.ndarray:
        return self._exploit_table()

    def q_values(self) -> np.ndarray:
        """(n_states, n_actions) read-only view of the optimistic plan's Q (what the agent acts on)."""
        view = self._plan_q.view()
        view.flags.writeable = False
        return view

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        phi = self._features[state, action]
        first = self._counts[state, action] == 0
        old_mean = 0.0 if first else self._reward_sums[state, action] / self._counts[state, action]
        if not first and self._next_states[state, action] != next_state:
            self.move_surprises += 1
        self._next_states[state, action] = next_state
        self._terminal_moves[state, action] = int(terminated)
        self._counts[state, action] += 1
        self._reward_sums[state, action] += reward
        new_mean = self._reward_sums[state, action] / self._counts[state, action]
        if first:
            self._feature_counts[self._active[state, action]] += 1
            # Sherman-Morrison: Λ⁻¹ and every pair's width after adding φφᵀ, without refactorising.
            direction = self._inverse_gram @ phi
            scale = 1.0 / (1.0 + float(phi @ direction))
            self._inverse_gram -= scale * np.outer(direction, direction)
            projections = self._project(direction)
            self._widths = np.sqrt(np.maximum(self._widths**2 - scale * projections**2, 0.0))
        self._target_sums += (new_mean - old_mean) * phi
        self._weights = self._fit()
        self._q_stale = True
        self._exploit_stale = True
        if first or (self.decisions + 1) % self.settings.replan_every == 0:
            self._plan()

    def exploration_level(self) -> float:
        """Fraction of legal pairs never tried (states never seen count with all actions)."""
        legal = self._legal_masks != 0
        return float((legal & ~self._tried()).sum() / legal.sum())


def check_inverse_gram(matrix: object) -> None:
    """A LearnerConfigError unless `matrix` is a finite, symmetric, positive definite square matrix (a Cholesky
    factorisation succeeds); a matrix of another shape is left to the shape check."""
    inverse = np.asarray(matrix)
    if inverse.ndim != 2 or inverse.shape[0] != inverse.shape[1] or inverse.dtype.kind != "f":
        return
    if not np.isfinite(inverse).all() or not np.allclose(
        inverse, inverse.T, rtol=0.0, atol=1e-9 * np.abs(inverse).max()
    ):
        raise LearnerConfigError("checkpoint inverse_gram is not a finite symmetric matrix")
    try:
        np.linalg.cholesky(inverse)
    except np.linalg.LinAlgError:
        raise LearnerConfigError("checkpoint inverse_gram is not positive definite") from None
