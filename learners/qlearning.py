"""Epsilon-greedy tabular Q-learning, the lecture's crawler learner, with epsilon and
learning-rate schedules.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any, ClassVar

import numpy as np

from learners.base import Checker, check_choice, check_real
from learners.td import TDAgent

EPSILON_SCHEDULES = ("constant", "linear", "exponential")


class QLearningAgent(TDAgent):
    """Q-learning: ``Q(s,a) += alpha_t * (r + gamma * max_{a' legal} Q(s',a') - Q(s,a))``.

    ``act`` takes a uniformly random legal action with probability epsilon_t, else the greedy one
    (ties at random). ``greedy_action`` and ``greedy_policy`` exploit ``Q`` only.

    Arguments (keyword-only; ``seed`` as for ``Agent``, the TD settings as for ``TDAgent``):
        epsilon: exploration probability at decision 0, in [0, 1]. Default 0.8, the lecture's value, so
            runs compare with its reference figures.
        epsilon_schedule: "constant" (epsilon forever), "linear" (to ``epsilon_final`` at
            ``epsilon_decay_decisions``, then flat) or "exponential"
            (``final + (start - final) * exp(-t / epsilon_decay_decisions)``). Default "constant", as
            in the lecture.
        epsilon_final: the floor the decaying schedules approach, in [0, 1]. Default 0.05: enough
            random moves to keep noticing a changed model, few enough not to spoil the gait.
        epsilon_decay_decisions: decisions (updates) until "linear" reaches the floor, or the time
            constant of "exponential"; > 0. Default 10000, about the decisions epsilon = 0.8 takes to
            find a stable crawler gait, so exploration fades once it usually has one.
    """

    name: ClassVar[str] = "qlearning"
    _hyperparameter_checks: ClassVar[dict[str, Checker]] = {
        "epsilon": partial(check_real, low=0.0, high=1.0),
        "epsilon_schedule": partial(check_choice, choices=EPSILON_SCHEDULES),
        "epsilon_final": partial(check_real, low=0.0, high=1.0),
        "epsilon_decay_decisions": partial(check_real, low=0.0, low_open=True),
        **TDAgent._hyperparameter_checks,
    }

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        seed: int | None = None,
        epsilon: float = 0.8,
        epsilon_schedule: str = "constant",
        epsilon_final: float = 0.05,
        epsilon_decay_decisions: float = 10_000,
        **td_settings: Any,
    ) -> None:
        super().__init__(n_states, n_actions, locals(), seed=seed, **td_settings)

    def current_epsilon(self) -> float:
        """Exploration probability for the next decision under the epsilon schedule."""
        if self.epsilon_schedule == "constant":
            return self.epsilon
        progress = self.decisions / self.epsilon_decay_decisions
        if self.epsilon_schedule == "linear":
            return self.epsilon + (self.epsilon_final - self.epsilon) * min(1.0, progress)
        return self.epsilon_final + (self.epsilon - self.epsilon_final) * math.exp(-progress)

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
