"""The base of the linear learners over features, Q(s,a) = φ(s,a)·w: `FeatureAgent` (the feature matrix, the
feature-count exploration bonus, checkpoints that keep the features) and `FeatureSettings`, which their settings
extend.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from learners.base import Agent
from learners.features import check_features, onehot_features
from learners.settings import BonusScale, LearnerConfigError, Settings, check_label, setting


@dataclasses.dataclass(frozen=True)
class FeatureSettings(Settings):
    """The setting every feature agent takes: the name of its features."""

    feature_set: str = setting(
        "onehot",
        check_label,
        'the name of the features φ was built from ("onehot", or a task\'s own, such as the crawler\'s "tiles" or '
        '"kinematic").',
        'Default "onehot", the only set a learner builds itself; any other name needs the matrix from the task.',
    )


def check_move_model(move_model: object, n_states: int, n_actions: int) -> np.ndarray:
    """``move_model`` as an (n_states, n_actions) int64 array of next states, -1 where none is predicted (all of
    them when ``move_model`` is None), or LearnerConfigError."""
    if move_model is None:
        return np.full((n_states, n_actions), -1, dtype=np.int64)
    array = np.asarray(move_model)
    if array.shape != (n_states, n_actions) or array.dtype.kind not in "iu":
        raise LearnerConfigError(
            f"move_model must be an integer array of shape ({n_states}, {n_actions}), got {array.dtype} {array.shape}"
        )
    if array.size and (array.min() < -1 or array.max() >= n_states):
        raise LearnerConfigError(f"move_model must hold next states in [0, {n_states}) or -1 (none predicted)")
    return array.astype(np.int64)


class FeatureAgent(Agent):
    """The base of the linear learners: Q(s,a) = φ(s,a)·w over a fixed feature matrix φ.

    The matrix is the third positional argument, an (n_states, n_actions, n_features) float array that the
    task computes; it is checkpointed with the weights, so a checkpoint restores the exact features. Without
    one the features are one-hot, and ``feature_set`` must say so.

    The exploration bonus of a pair is ``k`` times the mean of ``1 / (n_i + 1)`` over its active features
    (weighted by |φ_i|), where ``n_i`` counts the updates in which feature ``i`` was active: a pair is new to
    the agent only as far as its features are. With one-hot features it is the tabular ``k / (N(s,a) + 1)``.

    Its settings extend `FeatureSettings`; those with a bonus mix in `BonusScale` (``k``).
    """

    _array_names: ClassVar[tuple[str, ...]] = (*Agent._array_names, "features", "weights", "feature_counts")

    uses_features: ClassVar[bool] = True
    settings: FeatureSettings

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:
        if features is None:
            if self.settings.feature_set != "onehot":
                raise LearnerConfigError(
                    f"feature_set {self.settings.feature_set!r} needs its feature matrix from the task; "
                    "only 'onehot' is built by the learner"
                )
            features = onehot_features(self.n_states, self.n_actions)
        self._features = check_features(features, self.n_states, self.n_actions)
        n_features = self._features.shape[2]
        self._weights = np.zeros(n_features, dtype=np.float64)
        self._feature_counts = np.zeros(n_features, dtype=np.int64)

    def _after_load(self) -> None:
        # Derived from the features, not checkpointed.
        magnitude = np.abs(self._features)
        self._bonus_weights = magnitude / magnitude.sum(axis=2, keepdims=True)
        self._active = self._features != 0
        self._squared_norms = np.einsum("saf,saf->sa", self._features, self._features)
        self._q = self._features @ self._weights
        self._q_stale = False

    @classmethod
    def _build_from_checkpoint(cls, config: dict[str, Any], state: dict[str, Any]) -> Agent:
        arrays = state.get("arrays")
        features = arrays.get("features") if isinstance(arrays, dict) else None
        if not isinstance(arrays, dict) or features is None:
            raise LearnerConfigError("checkpoint lacks the feature matrix ('features')")
        n_states, n_actions = config.pop("n_states"), config.pop("n_actions")
        if not cls.uses_move_model:
            return cls(n_states, n_actions, np.asarray(features), **config)
        # An agent that plans on a move model keeps it as "predicted_next_states" (-1 where none was given).
        predicted = arrays.get("predicted_next_states")
        if predicted is None:
            raise LearnerConfigError("checkpoint lacks the move model ('predicted_next_states')")
        return cls(n_states, n_actions, np.asarray(features), np.asarray(predicted), **config)

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """As `Agent.load_state_dict`; the checkpoint's features pass the same checks as the constructor's."""
        arrays = state.get("arrays") if isinstance(state, Mapping) else None
        if isinstance(arrays, dict) and "features" in arrays:
            check_features(arrays["features"], self.n_states, self.n_actions)
            if "weights" in arrays and np.shape(arrays["weights"]) != (np.shape(arrays["features"])[2],):
                raise LearnerConfigError("checkpoint weights do not match its features")
        super().load_state_dict(state)

    # ----- values -------------------------------------------------------------------------------
    def _values(self, state: int) -> np.ndarray:
        return self._features[state] @ self._weights

    def _bonus_scale(self) -> float:
        """k of the feature-count bonus: the settings' (`BonusScale`), else none."""
        return self.settings.bonus_scale if isinstance(self.settings, BonusScale) else 0.0

    def _bonus(self, state: int | np.ndarray) -> np.ndarray:
        return self._bonus_scale() * (self._bonus_weights[state] @ (1.0 / (self._feature_counts + 1.0)))

    def _optimistic(self, state: int) -> np.ndarray:
        """Q(state, ·) plus the exploration bonus: what the agent acts on."""
        return self._values(state) + self._bonus(state)

    def _refresh(self) -> None:
        if self._q_stale:
            self._q = self._features @ self._weights
            self._q_stale = False

    def _greedy_table(self) -> np.ndarray:
        self._refresh()
        return self._q

    def q_values(self) -> np.ndarray:
        """(n_states, n_actions) read-only view of Q = φ·w (without the bonus)."""
        self._refresh()
        return super().q_values()

    def weights(self) -> np.ndarray:
        """(n_features,) read-only view of the weights w."""
        view = self._weights.view()
        view.flags.writeable = False
        return view

    def state_dict(self) -> dict[str, Any]:
        self._refresh()
        return super().state_dict()

    def _count_features(self, state: int, action: int) -> None:
        self._counts[state, action] += 1
        self._feature_counts[self._active[state, action]] += 1

    def exploration_level(self) -> float:
        """Mean bonus over the legal pairs of the states seen so far (k before any)."""
        seen = np.flatnonzero(self._seen_states)
        if seen.size == 0:
            return self._bonus_scale()
        return float(self._bonus(seen)[self._legal_masks[seen] != 0].mean())
