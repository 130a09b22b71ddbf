"""The temporal-difference base of the Q-learning agents: learning-rate schedules, discount and
initial values, and the one-step update ``Q(s,a) += alpha_t * (target - Q(s,a))``.
"""

from __future__ import annotations

import inspect
import math
from abc import abstractmethod
from collections.abc import Mapping
from functools import partial
from typing import Any, ClassVar

import numpy as np

from learners.base import DISCOUNT, VALUE, Agent, Checker, LearnerConfigError, check_choice, check_real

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


class TDAgent(Agent):
    """Tabular TD control: ``Q(s,a) += alpha_t * (r + gamma * max_{a' legal} B(s',a') - Q(s,a))``.

    ``B`` is what a subclass bootstraps on (``_bootstrap_values``); the target is ``r`` alone when
    the transition terminated. ``alpha_t`` follows ``alpha_schedule`` with N(s,a) counted before the
    step. ``Q`` starts at ``initial_q`` everywhere, and ``greedy_action`` / ``greedy_policy`` exploit
    ``Q`` alone.

    Arguments (keyword-only; a subclass passes them on through ``**td_settings``):
        alpha: learning rate of the "constant" schedule, in (0, 1]. Default 0.5: quick on deterministic
            moves, yet averaging noisy rewards over a few visits.
        alpha_schedule: "constant" (``alpha``), "inverse_count" (1/N(s,a), the sample mean; converges to
            Q* on deterministic tasks) or "polynomial" (1/N(s,a)**omega). Default "constant", the
            lecture's rule, which keeps tracking a changing task.
        omega: exponent of "polynomial", in (0.5, 1] so the step sizes still satisfy Robbins-Monro.
            Default 0.8, a common choice that forgets early estimates faster than 1/N.
        gamma: discount in [0, 1). Default 0.9: a horizon long enough for a near-optimal crawler gait
            and short enough to learn it quickly.
        initial_q: value of every pair before learning. Default 0.0, neutral: the subclasses explore by
            other means; a value above the returns makes the agent optimistic as well.

    A subclass constructor takes its own hyperparameters as keyword arguments and the TD settings as
    ``**td_settings``, and calls ``super().__init__(n_states, n_actions, locals(), seed=seed,
    **td_settings)``; its ``_hyperparameter_checks`` lists its own checks before
    ``TDAgent._hyperparameter_checks``. So that ``inspect.signature`` and ``help`` still show every
    argument with its default, the subclass constructor's signature is given the TD settings in
    place of ``**td_settings`` when the class is created.
    """

    _hyperparameter_checks: ClassVar[dict[str, Checker]] = {
        "alpha": partial(check_real, low=0.0, high=1.0, low_open=True),
        "alpha_schedule": partial(check_choice, choices=ALPHA_SCHEDULES),
        "omega": partial(check_real, low=0.5, high=1.0, low_open=True),
        "gamma": DISCOUNT,
        "initial_q": VALUE,
    }

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        own: Mapping[str, Any],
        /,
        *,
        seed: int | None = None,
        alpha: float = 0.5,
        alpha_schedule: str = "constant",
        omega: float = 0.8,
        gamma: float = 0.9,
        initial_q: float = 0.0,
    ) -> None:
        super().__init__(n_states, n_actions, seed=seed)
        self._set_hyperparameters({**own, **locals()})
        self._q.fill(self.initial_q)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        init = vars(cls).get("__init__")
        if init is None:
            return
        signature = inspect.signature(init)
        own = [p for p in signature.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
        if len(own) == len(signature.parameters):  # no **td_settings: the signature is complete already
            return
        names = {p.name for p in own}
        td_settings = [
            p
            for p in inspect.signature(TDAgent.__init__).parameters.values()
            if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name not in names
        ]
        init.__signature__ = signature.replace(parameters=[*own, *td_settings])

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
            target += self.gamma * float(self._bootstrap_values(next_state)[next_legal].max())
        if not math.isfinite(target):  # the hyperparameter bounds rule it out; never let it into the table
            raise LearnerConfigError(f"the TD target of ({state}, {action}) is {target}: the values overflow")
        self._counts[state, action] += 1
        alpha = step_size(self.alpha_schedule, self.alpha, self.omega, int(self._counts[state, action]))
        self._q[state, action] += alpha * (target - self._q[state, action])
