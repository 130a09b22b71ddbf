"""Approximate Q-learning over features, Q(s,a) = φ(s,a)·w, with the lecture's generalised exploration function.
With one-hot features approx is its tabular twin.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from learners.feature_agent import FeatureAgent, FeatureSettings
from learners.settings import DISCOUNT, SCALE, STEP, UNIT, BonusScale, LearnerConfigError, check_bonus_scale, setting


@dataclasses.dataclass(frozen=True)
class ApproxSettings(BonusScale, FeatureSettings):
    """The hyperparameters of `Approx` (and of `Search`'s learning phase)."""

    alpha: float = setting(
        0.5,
        STEP,
        "the step, as the fraction of the TD error that Q(s,a) moves by, in (0, 1].",
        "Default 0.5, as for the tabular learners: near-deterministic moves learn fast, noisy rewards still average.",
    )
    gamma: float = setting(
        0.9,
        DISCOUNT,
        "discount in [0, 1).",
        "Default 0.9, the tabular learners' default, so a comparison isolates what the features change.",
    )
    k: float | None = setting(
        None,
        check_bonus_scale,
        "bonus scale, >= 0; 0 leaves only epsilon to explore.",
        "Default None, meaning reward_bound / (4 * (1 - gamma)), the scale explore uses. The resolved value is stored.",
    )
    reward_bound: float = setting(
        1.0,
        SCALE,
        "an upper bound on |reward| of one step, > 0, used only for the default k.",
        "Default 1.0, right for 0/1-reward tasks; set it from the task.",
    )
    epsilon: float = setting(
        0.0, UNIT, "probability of a random legal action, in [0, 1].", "Default 0.0: the bonus explores."
    )


class Approx(FeatureAgent):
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

    Hyperparameters: `ApproxSettings`.
    """

    name: ClassVar[str] = "approx"
    settings_class: ClassVar[type[ApproxSettings]] = ApproxSettings
    settings: ApproxSettings

    def _choose(self, state: int, legal: np.ndarray) -> int:
        if self.settings.epsilon > 0.0 and self.rng.random() < self.settings.epsilon:
            choices = np.flatnonzero(legal)
            return int(choices[self.rng.integers(choices.size)])
        return self._argmax(self._optimistic(state), legal)

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        target = reward
        if next_legal is not None:
            target += self.settings.gamma * float(self._optimistic(next_state)[next_legal].max())
        if not np.isfinite(target):  # the hyperparameter bounds rule it out; never let it into the weights
            raise LearnerConfigError(f"the TD target of ({state}, {action}) is {target}: the values overflow")
        phi = self._features[state, action]
        error = target - float(phi @ self._weights)
        self._count_features(state, action)
        self._weights += (self.settings.alpha / self._squared_norms[state, action] * error) * phi
        self._q_stale = True
