"""The temporal-difference base of the Q-learning agents: learning-rate schedules, discount and
initial values (`TDSettings`, which the TD agents' settings extend), and the one-step update
``Q(s,a) += alpha_t * (target - Q(s,a))``.
"""

from __future__ import annotations

import dataclasses
import math
from abc import abstractmethod
from functools import partial
from typing import ClassVar

import numpy as np

from learners.base import Agent
from learners.settings import (
    DISCOUNT,
    STEP,
    VALUE,
    LearnerConfigError,
    Settings,
    check_choice,
    check_real,
    setting,
)

ALPHA_SCHEDULES = ("constant", "inverse_count", "polynomial")


def step_size(schedule: str, alpha: float, omega: float, count: int) -> float:
    """Learning rate for the ``count``-th update of a pair (count >= 1) under an alpha schedule.

    "constant" uses ``alpha``; "inverse_count" is 1/N (the running mean, exact for deterministic
    tasks); "polynomial" is 1/N**omega, which with omega in (0.5, 1] still meets the Robbins-Monro
    conditions but forgets early, optimistic targets faster than 1/N.
    """
    if schedule == "constant":
        return alpha
    if schedule == "inverse_count":
        return 1.0 / count
    return 1.0 / count**omega


@dataclasses.dataclass(frozen=True)
class TDSettings(Settings):
    """The TD settings every TD agent takes (listed after the agent's own)."""

    listed_last: ClassVar[bool] = True
    alpha: float = setting(
        0.5,
        STEP,
        'learning rate of the "constant" schedule, in (0, 1].',
        "Default 0.5: quick on deterministic moves, yet averaging noisy rewards over a few visits.",
    )
    alpha_schedule: str = setting(
        "constant",
        partial(check_choice, choices=ALPHA_SCHEDULES),
        '"constant" (alpha), "inverse_count" (1/N(s,a), the sample mean; converges to Q* on deterministic tasks) or '
        '"polynomial" (1/N(s,a)**omega).',
        'Default "constant", the lecture\'s rule, which keeps tracking a changing task.',
    )
    omega: float = setting(
        0.8,
        partial(check_real, low=0.5, high=1.0, low_open=True),
        'exponent of "polynomial", in (0.5, 1] so the step sizes still satisfy Robbins-Monro.',
        "Default 0.8, a common choice that forgets early estimates faster than 1/N.",
    )
    gamma: float = setting(
        0.9,
        DISCOUNT,
        "discount in [0, 1).",
        "Default 0.9: a horizon long enough for a near-optimal crawler gait and short enough to learn it quickly.",
    )
    initial_q: float = setting(
        0.0,
        VALUE,
        "value of every pair before learning.",
        "Default 0.0, neutral: the subclasses explore by other means; a value above the returns makes the agent "
        "optimistic as well.",
    )


class TDAgent(Agent):
    """Tabular TD control: ``Q(s,a) += alpha_t * (r + gamma * max_{a' legal} B(s',a') - Q(s,a))``.

    ``B`` is what a subclass bootstraps on (``_bootstrap_values``); the target is ``r`` alone when
    the transition terminated. ``alpha_t`` follows ``alpha_schedule`` with N(s,a) counted before the
    step. ``Q`` starts at ``initial_q`` everywhere, and ``greedy_action`` / ``greedy_policy`` exploit
    ``Q`` alone.

    Its settings extend `TDSettings` (alpha and its schedule, gamma, initial_q).
    """

    settings: TDSettings

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:
        self._q.fill(self.settings.initial_q)

    @abstractmethod
    def _bootstrap_values(self, state: int) -> np.ndarray:
        """Per-action values of ``state`` whose legal maximum the TD target discounts."""

    def _greedy_table(self) -> np.ndarray:
        return self._q

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        target = reward
        if next_legal is not None:
            target += self.settings.gamma * float(self._bootstrap_values(next_state)[next_legal].max())
        if not math.isfinite(target):  # the hyperparameter bounds rule it out; never let it into the table
            raise LearnerConfigError(f"the TD target of ({state}, {action}) is {target}: the values overflow")
        self._counts[state, action] += 1
        settings = self.settings
        alpha = step_size(settings.alpha_schedule, settings.alpha, settings.omega, int(self._counts[state, action]))
        self._q[state, action] += alpha * (target - self._q[state, action])
