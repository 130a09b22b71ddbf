"""Q-learning with the lecture's exploration function f(u, n) = u + k / n, used both to act and
in the TD target so that optimism about rarely tried pairs propagates back along paths.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from learners.base import Agent, LearnerConfigError, check_real, check_td_settings, step_size


class ExplorationQAgent(Agent):
    """Count-based optimistic Q-learning.

    With bonus ``b(s,a) = k / (N(s,a) + 1)`` and ``f(s,a) = Q(s,a) + b(s,a)``:

    - ``act`` is the pure argmax over legal actions of ``f`` (no epsilon), ties at random;
    - ``update`` uses the target ``r + gamma * max_{a' legal} f(s',a')`` (``r`` if terminated);
    - ``greedy_action`` / ``greedy_policy`` exploit ``Q`` alone, without the bonus.

    The count is shifted by one (the lecture writes k / n) so a never-tried pair gets the largest
    finite bonus, k, and every visit lowers it: nothing is divided by zero and no value is infinite.
    ``q_values`` returns ``Q`` (without the bonus).

    Arguments (all keyword-only after ``n_states``, ``n_actions``):
        seed: RNG seed (tie-breaking only), see ``Agent``. Default None.
        k: bonus scale, >= 0; 0 turns this into greedy Q-learning. Default None, meaning
            ``reward_bound / (4 * (1 - gamma))``, a quarter of the largest possible Q-value: the bonus
            must be on the scale of Q-values, not of one reward, or the agent locks into the first
            positive loop it finds (on the classic crawler a small k never left it; k = 50 at
            gamma = 0.9 found the gait), but a bonus as large as the largest Q keeps it exploring
            long after it has found the gait. On Crawler-v0 (10 seeds, 10,000 decisions, bound
            0.059 m): k = 0.59 (the full bound) ended at a median 0 % of the optimal speed, k = 0.3 at
            64 %, k = 0.15 (the quarter) at 84 %, k = 0.05 at 46 % (6,000 decisions). The resolved
            value is stored.
        reward_bound: an upper bound on |reward| of one step, > 0; only used for the default of ``k``.
            Default 1.0, right for 0/1-reward tasks; set it from the task (e.g. the furthest one bucket
            move can carry the body).
        gamma: discount in [0, 1). Default 0.9, as for ``QLearningAgent`` (gamma >= 0.89 needed for
            90 % of the crawler's best gait).
        alpha: learning rate of the "constant" schedule, in (0, 1]. Default 0.5, as for ``QLearningAgent``.
        alpha_schedule: "constant", "inverse_count" (1/N) or "polynomial" (1/N**omega). Default "constant".
        omega: exponent of "polynomial", in (0.5, 1]. Default 0.8.
        initial_q: value of every pair before learning. Default 0.0: the bonus already supplies the
            optimism, so Q itself can start neutral.
    """

    name: ClassVar[str] = "explore"

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        seed: int | None = None,
        k: float | None = None,
        reward_bound: float = 1.0,
        gamma: float = 0.9,
        alpha: float = 0.5,
        alpha_schedule: str = "constant",
        omega: float = 0.8,
        initial_q: float = 0.0,
    ) -> None:
        super().__init__(n_states, n_actions, seed=seed)
        self._set_hyperparameters(
            k=k,
            reward_bound=reward_bound,
            gamma=gamma,
            alpha=alpha,
            alpha_schedule=alpha_schedule,
            omega=omega,
            initial_q=initial_q,
        )
        self._q.fill(self.initial_q)

    def _set_hyperparameters(
        self,
        *,
        k: float | None,
        reward_bound: float,
        gamma: float,
        alpha: float,
        alpha_schedule: str,
        omega: float,
        initial_q: float,
    ) -> None:
        reward_bound = check_real("reward_bound", reward_bound, 0.0, low_open=True)
        td_settings = check_td_settings(alpha, alpha_schedule, omega, gamma, initial_q)
        default_k = reward_bound / (4.0 * (1.0 - td_settings["gamma"]))
        if k is None and not default_k < 1e300:  # the bonus must stay finite when added to Q
            raise LearnerConfigError("reward_bound / (4 (1 - gamma)) overflows; use a smaller reward_bound or set k")
        checked: dict[str, Any] = {
            "k": default_k if k is None else check_real("k", k, 0.0, 1e300),
            "reward_bound": reward_bound,
            **td_settings,
        }
        for key, value in checked.items():
            setattr(self, key, value)
        super()._set_hyperparameters(**checked)

    def _optimistic(self, state: int) -> np.ndarray:
        return self._q[state] + self.k / (self._counts[state] + 1.0)

    def exploration_level(self) -> float:
        """Mean bonus k / (N + 1) over the legal pairs of the states seen so far (k before any)."""
        seen = self._seen_states.astype(bool)
        if not seen.any():
            return float(self.k)
        legal = self._legal_masks[seen].astype(bool)
        return float((self.k / (self._counts[seen][legal] + 1.0)).mean())

    def _choose(self, state: int, legal: np.ndarray) -> int:
        return self._argmax(self._optimistic(state), legal)

    def _greedy_table(self) -> np.ndarray:
        return self._q

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        target = reward
        if next_legal is not None:
            target += self.gamma * float(self._optimistic(next_state)[next_legal].max())
        self._counts[state, action] += 1
        alpha = step_size(self.alpha_schedule, self.alpha, self.omega, int(self._counts[state, action]))
        self._q[state, action] += alpha * (target - self._q[state, action])
