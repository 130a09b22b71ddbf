"""Q-learning with the lecture's exploration function f(u, n) = u + k / n, used both to act and
in the TD target so that optimism about rarely tried pairs propagates back along paths.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from learners.settings import SCALE, BonusScale, check_bonus_scale, setting
from learners.td import TDAgent, TDSettings


@dataclasses.dataclass(frozen=True)
class ExploreSettings(BonusScale, TDSettings):
    """The hyperparameters of `Explore`: the bonus scale and the reward bound it is derived from, then the TD
    settings."""

    k: float | None = setting(
        None,
        check_bonus_scale,
        "bonus scale, >= 0; 0 turns this into greedy Q-learning.",
        "Default None, meaning reward_bound / (4 * (1 - gamma)), a quarter of the largest possible Q-value: on the "
        "scale of Q-values, so the agent leaves the first positive loop it finds, yet small enough to stop exploring "
        "once it has a good policy. The resolved value is stored.",
    )
    reward_bound: float = setting(
        1.0,
        SCALE,
        "an upper bound on |reward| of one step, > 0 (explore uses it only for the default k).",
        "Default 1.0, right for 0/1-reward tasks only; set it from the task (e.g. the furthest one bucket move can "
        "carry the body).",
    )


class Explore(TDAgent):
    """Count-based optimistic Q-learning.

    With bonus ``b(s,a) = k / (N(s,a) + 1)`` and ``f(s,a) = Q(s,a) + b(s,a)``:

    - ``act`` is the pure argmax over legal actions of ``f`` (no epsilon), ties at random;
    - ``update`` uses the target ``r + gamma * max_{a' legal} f(s',a')`` (``r`` if terminated);
    - ``greedy_action`` / ``greedy_policy`` exploit ``Q`` alone, without the bonus.

    The count is shifted by one (the lecture writes k / n) so a never-tried pair gets the largest
    finite bonus, k, and every visit lowers it: nothing is divided by zero and no value is infinite.
    ``q_values`` returns ``Q`` (without the bonus).

    Hyperparameters: `ExploreSettings`.
    """

    name: ClassVar[str] = "explore"
    settings_class: ClassVar[type[ExploreSettings]] = ExploreSettings
    settings: ExploreSettings

    def _bootstrap_values(self, state: int) -> np.ndarray:
        """``f(state, .) = Q + k / (N + 1)``: what the TD target maxes over, and what ``act`` maximises."""
        return self._q[state] + self.settings.bonus_scale / (self._counts[state] + 1.0)

    def exploration_level(self) -> float:
        """Mean bonus k / (N + 1) over the legal pairs of the states seen so far (k before any)."""
        seen = self._seen_states.astype(bool)
        if not seen.any():
            return float(self.settings.bonus_scale)
        legal = self._legal_masks[seen].astype(bool)
        return float((self.settings.bonus_scale / (self._counts[seen][legal] + 1.0)).mean())

    def _choose(self, state: int, legal: np.ndarray) -> int:
        return self._argmax(self._bootstrap_values(state), legal)
