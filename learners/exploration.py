"""Q-learning with the lecture's exploration function f(u, n) = u + k / n, used both to act and
in the TD target so that optimism about rarely tried pairs propagates back along paths.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from learners.base import BONUS, SCALE, Checker, LearnerConfigError
from learners.td import TDAgent


def check_bonus_scale(name: str, value: Any) -> float | None:
    """``k`` is None (resolved from the reward bound) or in [0, VALUE_LIMIT], so that Q + bonus stays finite."""
    return None if value is None else BONUS(name, value)


def resolve_bonus_scale(checked: dict[str, Any], fraction: int) -> dict[str, Any]:
    """Set a default ``k`` (None) to ``reward_bound / (fraction * (1 - gamma))``: 1/fraction of the largest Q."""
    if checked["k"] is None:
        default_k = checked["reward_bound"] / (fraction * (1.0 - checked["gamma"]))
        if not default_k < 1e300:  # the bonus must stay finite when added to Q
            raise LearnerConfigError(
                f"reward_bound / ({fraction} (1 - gamma)) overflows; use a smaller reward_bound or set k"
            )
        checked["k"] = default_k
    return checked


class ExplorationQAgent(TDAgent):
    """Count-based optimistic Q-learning.

    With bonus ``b(s,a) = k / (N(s,a) + 1)`` and ``f(s,a) = Q(s,a) + b(s,a)``:

    - ``act`` is the pure argmax over legal actions of ``f`` (no epsilon), ties at random;
    - ``update`` uses the target ``r + gamma * max_{a' legal} f(s',a')`` (``r`` if terminated);
    - ``greedy_action`` / ``greedy_policy`` exploit ``Q`` alone, without the bonus.

    The count is shifted by one (the lecture writes k / n) so a never-tried pair gets the largest
    finite bonus, k, and every visit lowers it: nothing is divided by zero and no value is infinite.
    ``q_values`` returns ``Q`` (without the bonus).

    Arguments (keyword-only; ``seed`` as for ``Agent``, the TD settings as for ``TDAgent``):
        k: bonus scale, >= 0; 0 turns this into greedy Q-learning. Default None, meaning
            ``reward_bound / (4 * (1 - gamma))``, a quarter of the largest possible Q-value: on the
            scale of Q-values, so the agent leaves the first positive loop it finds, yet small enough to
            stop exploring once it has a good policy. The resolved value is stored.
        reward_bound: an upper bound on |reward| of one step, > 0 (explore uses it only for the default ``k``).
            Default 1.0, right for 0/1-reward tasks only; set it from the task (e.g. the furthest one
            bucket move can carry the body).
    """

    name: ClassVar[str] = "explore"
    _hyperparameter_checks: ClassVar[dict[str, Checker]] = {
        "k": check_bonus_scale,
        "reward_bound": SCALE,
        **TDAgent._hyperparameter_checks,
    }

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        seed: int | None = None,
        k: float | None = None,
        reward_bound: float = 1.0,
        **td_settings: Any,
    ) -> None:
        super().__init__(n_states, n_actions, locals(), seed=seed, **td_settings)

    def _resolve_hyperparameters(self, checked: dict[str, Any]) -> dict[str, Any]:
        return resolve_bonus_scale(checked, 4)

    def _bootstrap_values(self, state: int) -> np.ndarray:
        """``f(state, .) = Q + k / (N + 1)``: what the TD target maxes over, and what ``act`` maximises."""
        return self._q[state] + self.k / (self._counts[state] + 1.0)

    def exploration_level(self) -> float:
        """Mean bonus k / (N + 1) over the legal pairs of the states seen so far (k before any)."""
        seen = self._seen_states.astype(bool)
        if not seen.any():
            return float(self.k)
        legal = self._legal_masks[seen].astype(bool)
        return float((self.k / (self._counts[seen][legal] + 1.0)).mean())

    def _choose(self, state: int, legal: np.ndarray) -> int:
        return self._argmax(self._bootstrap_values(state), legal)
