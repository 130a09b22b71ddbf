"""Linear learners over features, Q(s,a) = φ(s,a)·w: their base (`FeatureAgent`: the feature matrix, the
feature-count exploration bonus, checkpoints that keep the features) and approximate Q-learning with the
lecture's generalised exploration function. With one-hot features approx is its tabular twin.
"""

from __future__ import annotations

from functools import partial
from typing import Any, ClassVar

import numpy as np

from learners.base import DISCOUNT, SCALE, Agent, Checker, LearnerConfigError, check_real
from learners.exploration import check_bonus_scale, resolve_bonus_scale
from learners.features import check_features, onehot_features


def check_label(name: str, value: Any) -> str:
    """A feature-set label: a short non-empty string (the task resolves it; the learner records it)."""
    if not isinstance(value, str) or not value or len(value) > 100:
        raise LearnerConfigError(f"{name} must be a non-empty string of at most 100 characters, got {value!r}")
    return value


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

    Arguments (keyword-only; ``seed`` as for ``Agent``):
        feature_set: the name of the features φ was built from ("onehot", or a task's own, such as the
            crawler's "tiles" or "kinematic"). Default "onehot", the only set a learner builds itself;
            any other name needs the matrix from the task.
    """

    _array_names: ClassVar[tuple[str, ...]] = (*Agent._array_names, "features", "weights", "feature_counts")

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        features: np.ndarray | None,
        arguments: dict[str, Any],
        /,
        *,
        seed: int | None,
    ) -> None:
        super().__init__(n_states, n_actions, seed=seed)
        self._set_hyperparameters(arguments)  # the subclass's constructor arguments
        if features is None:
            if self.feature_set != "onehot":
                raise LearnerConfigError(
                    f"feature_set {self.feature_set!r} needs its feature matrix from the task; "
                    "only 'onehot' is built by the learner"
                )
            features = onehot_features(self.n_states, self.n_actions)
        self._features = check_features(features, self.n_states, self.n_actions)
        n_features = self._features.shape[2]
        self._weights = np.zeros(n_features, dtype=np.float64)
        self._feature_counts = np.zeros(n_features, dtype=np.int64)
        self._after_load()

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
        if features is None:
            raise LearnerConfigError("checkpoint lacks the feature matrix ('features')")
        n_states, n_actions = config.pop("n_states"), config.pop("n_actions")
        if not cls.uses_move_model:
            return cls(n_states, n_actions, np.asarray(features), **config)
        # An agent that plans on a move model keeps it as "predicted_next_states" (-1 where none was given).
        predicted = arrays.get("predicted_next_states")
        if predicted is None:
            raise LearnerConfigError("checkpoint lacks the move model ('predicted_next_states')")
        return cls(n_states, n_actions, np.asarray(features), np.asarray(predicted), **config)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """As `Agent.load_state_dict`; the checkpoint's features pass the same checks as the constructor's."""
        arrays = state.get("arrays") if isinstance(state, dict) else None
        if isinstance(arrays, dict) and "features" in arrays:
            check_features(arrays["features"], self.n_states, self.n_actions)
            if "weights" in arrays and np.shape(arrays["weights"]) != (np.shape(arrays["features"])[2],):
                raise LearnerConfigError("checkpoint weights do not match its features")
        super().load_state_dict(state)

    # ----- values -------------------------------------------------------------------------------
    def _values(self, state: int) -> np.ndarray:
        return self._features[state] @ self._weights

    def _bonus(self, state: int | np.ndarray) -> np.ndarray:
        return self.k * (self._bonus_weights[state] @ (1.0 / (self._feature_counts + 1.0)))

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
            return float(self.k)
        return float(self._bonus(seen)[self._legal_masks[seen] != 0].mean())


class ApproxQAgent(FeatureAgent):
    """Approximate Q-learning: ``w += alpha / |φ(s,a)|² · (target - φ(s,a)·w) · φ(s,a)``.

    The target is ``r + gamma * max_{a' legal} f(s', a')`` with ``f = Q + bonus`` (the exploration function,
    so optimism propagates back along paths as in ``explore``), ``r`` alone if terminated. Dividing by
    |φ|² is the normalised least-mean-squares step: one update is one gradient step of size
    ``alpha / |φ|²`` on ``(target - φ·w)² / 2``, which moves Q(s,a) itself the fraction ``alpha`` of the way
    to the target whatever the features' scale, and other pairs as far as they share its features.
    ``act`` takes a random legal action with probability ``epsilon`` (a coin is drawn only when
    ``epsilon > 0``), else the argmax of ``f``. Greedy actions use Q alone.

    With one-hot features, ``k = 0`` and ``epsilon`` the lecture's 0.8 this is ``qlearning`` exactly; with
    the default bonus and ``epsilon = 0`` it is ``explore``.

    Arguments (``features`` positional, the rest keyword-only; ``seed`` as for ``Agent``, ``feature_set`` as
    for ``FeatureAgent``):
        alpha: the step, as the fraction of the TD error that Q(s,a) moves by, in (0, 1]. Default 0.5, as
            for the tabular learners: near-deterministic moves learn fast, noisy rewards still average.
        gamma: discount in [0, 1). Default 0.9, the tabular learners' default, so a comparison isolates what
            the features change.
        k: bonus scale, >= 0; 0 leaves only epsilon to explore. Default None, meaning
            ``reward_bound / (4 * (1 - gamma))``, the scale ``explore`` uses. The resolved value is stored.
        reward_bound: an upper bound on |reward| of one step, > 0, used only for the default ``k``. Default 1.0,
            right for 0/1-reward tasks; set it from the task.
        epsilon: probability of a random legal action, in [0, 1]. Default 0.0: the bonus explores.
    """

    name: ClassVar[str] = "approx"
    _hyperparameter_checks: ClassVar[dict[str, Checker]] = {
        "feature_set": check_label,
        "alpha": partial(check_real, low=0.0, high=1.0, low_open=True),
        "gamma": DISCOUNT,
        "k": check_bonus_scale,
        "reward_bound": SCALE,
        "epsilon": partial(check_real, low=0.0, high=1.0),
    }

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        features: np.ndarray | None = None,
        /,
        *,
        seed: int | None = None,
        feature_set: str = "onehot",
        alpha: float = 0.5,
        gamma: float = 0.9,
        k: float | None = None,
        reward_bound: float = 1.0,
        epsilon: float = 0.0,
    ) -> None:
        super().__init__(n_states, n_actions, features, locals(), seed=seed)

    def _resolve_hyperparameters(self, checked: dict[str, Any]) -> dict[str, Any]:
        return resolve_bonus_scale(checked, 4)

    def _choose(self, state: int, legal: np.ndarray) -> int:
        if self.epsilon > 0.0 and self.rng.random() < self.epsilon:
            choices = np.flatnonzero(legal)
            return int(choices[self.rng.integers(choices.size)])
        return self._argmax(self._optimistic(state), legal)

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        target = reward
        if next_legal is not None:
            target += self.gamma * float(self._optimistic(next_state)[next_legal].max())
        if not np.isfinite(target):  # the hyperparameter bounds rule it out; never let it into the weights
            raise LearnerConfigError(f"the TD target of ({state}, {action}) is {target}: the values overflow")
        phi = self._features[state, action]
        error = target - float(phi @ self._weights)
        self._count_features(state, action)
        self._weights += (self.alpha / self._squared_norms[state, action] * error) * phi
        self._q_stale = True
