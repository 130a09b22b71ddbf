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
from learners.model_planner import ModelPlanner, ModelPlannerSettings
from learners.settings import BONUS, POSITIVE_COUNT, LearnerConfigError, positive, setting

# Features count as sparse, and products go through their nonzero entries, when no pair has more than a
# 1 / SPARSE_SHARE of them nonzero (the default set has at most 10 of 232).
SPARSE_SHARE = 4


@dataclasses.dataclass(frozen=True)
class LinUCBSettings(ModelPlannerSettings):
    """The hyperparameters of `LinUCB`."""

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


class LinUCB(ModelPlanner):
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
    _array_names: ClassVar[tuple[str, ...]] = (
        *ModelPlanner._array_names,
        "inverse_gram",
        "target_sums",
        "prior_weights",
    )
    settings_class: ClassVar[type[LinUCBSettings]] = LinUCBSettings
    settings: LinUCBSettings

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:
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
        self._weights = self._fit()
        self._q_stale = True

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """As `ModelPlanner.load_state_dict`; its Λ⁻¹ must be symmetric positive definite, as every
        ridge-regularised inverse Gram matrix is: otherwise a width is NaN or a bound negative."""
        arrays = state.get("arrays") if isinstance(state, Mapping) else None
        if isinstance(arrays, dict) and "inverse_gram" in arrays:
            check_inverse_gram(arrays["inverse_gram"])
        super().load_state_dict(state)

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
    def _untried_rewards(self) -> np.ndarray:
        """The ridge prediction plus its confidence bound, capped at R_max."""
        self._refresh()
        bound = self.settings.reward_bound
        return np.minimum(self._q + self.settings.beta * bound * self._widths, bound)

    def _replans(self, first: bool) -> bool:
        return first or (self.decisions + 1) % self.settings.replan_every == 0

    def _learn_model(self, state: int, action: int, first: bool, old_mean: float, new_mean: float) -> None:
        phi = self._features[state, action]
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
