"""Epsilon-greedy tabular Q-learning, the lecture's crawler learner, with epsilon and
learning-rate schedules.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from learners.base import Agent, check_choice, check_real, check_td_settings, step_size

EPSILON_SCHEDULES = ("constant", "linear", "exponential")


class QLearningAgent(Agent):
    """Q-learning: ``Q(s,a) += alpha_t * (r + gamma * max_{a' legal} Q(s',a') - Q(s,a))``.

    ``act`` takes a uniformly random legal action with probability epsilon_t, else the greedy one
    (ties at random). ``greedy_action`` and ``greedy_policy`` exploit ``Q`` only.

    Arguments (all keyword-only after ``n_states``, ``n_actions``):
        seed: RNG seed, see ``Agent``. Default None.
        epsilon: exploration probability at decision 0, in [0, 1]. Default 0.8, the lecture's
            value; on the classic crawler it learnt a gait fastest (median 8.6k decisions vs 19k at 0.5).
        epsilon_schedule: "constant" (epsilon forever), "linear" (to ``epsilon_final`` at
            ``epsilon_decay_decisions``, then flat) or "exponential"
            (``final + (start - final) * exp(-t / epsilon_decay_decisions)``). Default "constant", as
            in the lecture, so the default agent matches the reference numbers.
        epsilon_final: the floor the decaying schedules approach, in [0, 1]. Default 0.05: enough
            random moves to keep noticing a changed model, few enough not to spoil the gait.
        epsilon_decay_decisions: decisions (updates) until "linear" reaches the floor, or the time
            constant of "exponential"; > 0. Default 10000, about the decisions epsilon = 0.8 needed
            to find a stable crawler gait, so exploration fades once it usually has one.
        alpha: learning rate of the "constant" schedule, in (0, 1]. Default 0.5: fast on
            deterministic moves, while averaging noisy physics rewards over a few visits.
        alpha_schedule: "constant" (``alpha``), "inverse_count" (1/N(s,a), the sample mean; converges to
            Q* on deterministic tasks) or "polynomial" (1/N(s,a)**omega). Default "constant".
        omega: exponent of "polynomial", in (0.5, 1] so the step sizes still satisfy Robbins-Monro.
            Default 0.8, a common choice that forgets early estimates faster than 1/N.
        gamma: discount in [0, 1). Default 0.9: on the classic crawler gamma >= 0.89 was needed for
            90 % of the optimal gait (0.8, the GUI default, capped it at 51 %), and larger values slow
            learning; use 0.99 if the gait matters more than speed.
        initial_q: value of every pair before learning. Default 0.0; a positive value (above the
            returns) makes the agent optimistic and explore systematically.
    """

    name: ClassVar[str] = "qlearning"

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
        alpha: float = 0.5,
        alpha_schedule: str = "constant",
        omega: float = 0.8,
        gamma: float = 0.9,
        initial_q: float = 0.0,
    ) -> None:
        super().__init__(n_states, n_actions, seed=seed)
        self._set_hyperparameters(
            epsilon=epsilon,
            epsilon_schedule=epsilon_schedule,
            epsilon_final=epsilon_final,
            epsilon_decay_decisions=epsilon_decay_decisions,
            alpha=alpha,
            alpha_schedule=alpha_schedule,
            omega=omega,
            gamma=gamma,
            initial_q=initial_q,
        )
        self._q.fill(self.initial_q)

    def _set_hyperparameters(
        self,
        *,
        epsilon: float,
        epsilon_schedule: str,
        epsilon_final: float,
        epsilon_decay_decisions: float,
        alpha: float,
        alpha_schedule: str,
        omega: float,
        gamma: float,
        initial_q: float,
    ) -> None:
        checked: dict[str, Any] = {
            "epsilon": check_real("epsilon", epsilon, 0.0, 1.0),
            "epsilon_schedule": check_choice("epsilon_schedule", epsilon_schedule, EPSILON_SCHEDULES),
            "epsilon_final": check_real("epsilon_final", epsilon_final, 0.0, 1.0),
            "epsilon_decay_decisions": check_real(
                "epsilon_decay_decisions", epsilon_decay_decisions, 0.0, low_open=True
            ),
            **check_td_settings(alpha, alpha_schedule, omega, gamma, initial_q),
        }
        for key, value in checked.items():
            setattr(self, key, value)
        super()._set_hyperparameters(**checked)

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

    def _greedy_table(self) -> np.ndarray:
        return self._q

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        target = reward
        if next_legal is not None:
            target += self.gamma * float(self._q[next_state][next_legal].max())
        self._counts[state, action] += 1
        alpha = step_size(self.alpha_schedule, self.alpha, self.omega, int(self._counts[state, action]))
        self._q[state, action] += alpha * (target - self._q[state, action])
