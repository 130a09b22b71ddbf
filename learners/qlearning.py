"""Epsilon-greedy tabular Q-learning, the lecture's crawler learner, with epsilon and
learning-rate schedules.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial
from typing import ClassVar

import numpy as np

from learners.settings import UNIT, check_choice, positive, setting
from learners.td import TDAgent, TDSettings

EPSILON_SCHEDULES = ("constant", "linear", "exponential")


@dataclasses.dataclass(frozen=True)
class QLearningSettings(TDSettings):
    """The hyperparameters of `QLearning`: its epsilon schedule, then the TD settings."""

    epsilon: float = setting(
        0.8,
        UNIT,
        "exploration probability at decision 0, in [0, 1].",
        "Default 0.8, the lecture's value, so runs compare with its reference figures.",
    )
    epsilon_schedule: str = setting(
        "constant",
        partial(check_choice, choices=EPSILON_SCHEDULES),
        '"constant" (epsilon forever), "linear" (to epsilon_final at epsilon_decay_decisions, then flat) or '
        '"exponential" (final + (start - final) * exp(-t / epsilon_decay_decisions)).',
        'Default "constant", as in the lecture.',
    )
    epsilon_final: float = setting(
        0.05,
        UNIT,
        "the floor the decaying schedules approach, in [0, 1].",
        "Default 0.05: enough random moves to keep noticing a changed model, few enough not to spoil the gait.",
    )
    epsilon_decay_decisions: float = setting(
        10_000,
        positive(),
        'decisions (updates) until "linear" reaches the floor, or the time constant of "exponential"; > 0.',
        "Default 10000, about the decisions epsilon = 0.8 takes to find a stable crawler gait, so exploration fades "
        "once it usually has one.",
    )


class QLearning(TDAgent):
    """Q-learning: ``Q(s,a) += alpha_t * (r + gamma * max_{a' legal} Q(s',a') - Q(s,a))``.

    ``act`` takes a uniformly random legal action with probability epsilon_t, else the greedy one
    (ties at random). ``greedy_action`` and ``greedy_policy`` exploit ``Q`` only.

    Hyperparameters: `QLearningSettings`.
    """

    name: ClassVar[str] = "qlearning"
    settings_class: ClassVar[type[QLearningSettings]] = QLearningSettings
    settings: QLearningSettings

    def current_epsilon(self) -> float:
        """Exploration probability for the next decision under the epsilon schedule."""
        settings = self.settings
        if settings.epsilon_schedule == "constant":
            return settings.epsilon
        progress = self.decisions / settings.epsilon_decay_decisions
        if settings.epsilon_schedule == "linear":
            return settings.epsilon + (settings.epsilon_final - settings.epsilon) * min(1.0, progress)
        return settings.epsilon_final + (settings.epsilon - settings.epsilon_final) * math.exp(-progress)

    def exploration_level(self) -> float:
        """The current epsilon."""
        return self.current_epsilon()

    def _choose(self, state: int, legal: np.ndarray) -> int:
        # Always draw the coin so the RNG stream does not depend on epsilon being 0 or 1.
        if self.rng.random() < self.current_epsilon():
            choices = np.flatnonzero(legal)
            return int(choices[self.rng.integers(choices.size)])
        return self._argmax(self._q[state], legal)

    def _bootstrap_values(self, state: int) -> np.ndarray:
        return self._q[state]
