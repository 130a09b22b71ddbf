"""The base of the feature agents that plan for the long run on a learnt model (linucb, gp): `ModelPlanner` keeps
each tried pair's sample mean and next state, plans an optimistic table over the task's move model by policy
iteration, and exploits a plan over the tried pairs alone; a subclass supplies the optimistic rewards of the rest.
"""

from __future__ import annotations

import dataclasses
from abc import abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from learners.feature_agent import FeatureAgent, FeatureSettings, check_move_model
from learners.planning import policy_iteration
from learners.settings import DISCOUNT, SCALE, setting


@dataclasses.dataclass(frozen=True)
class ModelPlannerSettings(FeatureSettings):
    """The settings every `ModelPlanner` takes: the reward bound and the plan's discount."""

    reward_bound: float = setting(
        1.0,
        SCALE,
        "R_max, an upper bound on the reward of one step, > 0; it caps every optimistic reward and scales the bonus.",
        "Default 1.0, right for 0/1 rewards only; set it from the task.",
    )
    gamma: float = setting(
        0.99,
        DISCOUNT,
        "discount in [0, 1) of the plan.",
        "Default 0.99: a horizon of 100 decisions, long enough that a gait's cycle is not capped by discounting.",
    )


class ModelPlanner(FeatureAgent):
    """A feature agent that plans on a model of every legal pair (s, a):

    - reward: the pair's sample mean once tried; before that the subclass's ``_untried_rewards`` (optimistic);
    - next state: the one seen once tried (the latest seen counts, and ``move_surprises`` counts the times a
      pair's next state changed); before that ``move_model``'s prediction from the task, else the pair itself,
      so an unpredictable untried pair is worth its reward forever as in R-max.

    ``act`` is the argmax of the plan's Q (ties at random), re-planned when ``_replans`` says so by policy
    iteration warm-started from the last plan. Greedy actions plan on the tried pairs alone, untried ones valued
    at ``-R_max`` forever, so the exploited gait is one the agent has run, not one it imagines.
    """

    uses_move_model: ClassVar[bool] = True
    _array_names: ClassVar[tuple[str, ...]] = (
        *FeatureAgent._array_names,
        "reward_sums",
        "next_states",
        "terminal_moves",
        "predicted_next_states",
    )
    # Appended after the subclass's own arrays, so that linucb's checkpoints keep their order.
    _plan_array_names: ClassVar[tuple[str, ...]] = ("policy", "plan_values", "exploit_policy")
    _scalar_names: ClassVar[tuple[str, ...]] = (*FeatureAgent._scalar_names, "move_surprises")
    settings: ModelPlannerSettings

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:
        self._predicted_next_states = check_move_model(move_model, self.n_states, self.n_actions)
        shape = (self.n_states, self.n_actions)
        self._reward_sums = np.zeros(shape, dtype=np.float64)
        self._next_states = np.full(shape, -1, dtype=np.int64)
        self._terminal_moves = np.zeros(shape, dtype=np.int64)  # 1 where the pair's last move ended the episode
        self._policy = np.zeros(self.n_states, dtype=np.int64)
        self._plan_values = np.zeros(self.n_states, dtype=np.float64)  # the last plan's V: the next one's start
        self._exploit_policy = np.zeros(self.n_states, dtype=np.int64)
        self.move_surprises = 0
        super()._build(features, move_model)

    def _after_load(self) -> None:
        super()._after_load()
        self._self_loops = np.broadcast_to(np.arange(self.n_states)[:, None], (self.n_states, self.n_actions))
        self._exploit_stale = True

    def _start(self) -> None:
        self._plan(warm=False)  # a fresh agent's first plan: it has none to start from

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """As `FeatureAgent.load_state_dict`, then the plan the agent acts on (its Q is not checkpointed) rebuilt,
        warm-started from the checkpoint's last plan (its values and policy)."""
        super().load_state_dict(state)
        self._plan()

    # ----- the model ---------------------------------------------------------------------------
    def _tried(self) -> np.ndarray:
        return self._counts > 0

    def sample_means(self) -> np.ndarray:
        """(n_states, n_actions) each pair's mean reward so far (0 where untried)."""
        return self._reward_sums / np.maximum(self._counts, 1)

    @abstractmethod
    def _untried_rewards(self) -> np.ndarray:
        """(n_states, n_actions) the optimistic rewards of the pairs not tried yet (others are ignored)."""

    @abstractmethod
    def _replans(self, first: bool) -> bool:
        """Whether the decision just learnt from re-plans; ``first`` when its pair was tried for the first time."""

    @abstractmethod
    def _learn_model(self, state: int, action: int, first: bool, old_mean: float, new_mean: float) -> None:
        """Update the reward model after the pair's sample mean moved from ``old_mean`` to ``new_mean``."""

    def optimistic_rewards(self) -> np.ndarray:
        """(n_states, n_actions) rewards the agent plans on: sample means where tried, else the model's optimism."""
        return np.where(self._tried(), self.sample_means(), self._untried_rewards())

    def _model_next_states(self, untried_next: np.ndarray) -> np.ndarray:
        """Next states to plan on; a move that ended the episode leads to the virtual state n_states, worth 0."""
        seen = np.where(self._terminal_moves != 0, self.n_states, self._next_states)
        return np.where(self._tried(), seen, untried_next)

    def _solve(
        self, rewards: np.ndarray, next_states: np.ndarray, policy: np.ndarray, values: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`policy_iteration` on the model plus the virtual terminal state (reward 0 forever), which is dropped
        from what it returns."""
        if self._terminal_moves.any():
            rewards = np.vstack([rewards, np.zeros(self.n_actions)])
            next_states = np.vstack([next_states, np.full(self.n_actions, self.n_states)])
            legal = np.vstack([self._legal_masks != 0, np.ones(self.n_actions, dtype=bool)])
            policy = np.append(policy, 0)
            values = None if values is None else np.append(values, 0.0)
            q, best, policy = policy_iteration(rewards, next_states, legal, self.settings.gamma, policy, values)
            return q[:-1], best[:-1], policy[:-1]
        return policy_iteration(rewards, next_states, self._legal_masks != 0, self.settings.gamma, policy, values)

    def _plan(self, warm: bool = True) -> None:
        predicted = self._predicted_next_states
        untried_next = np.where(predicted >= 0, predicted, self._self_loops)
        rewards, next_states = self.optimistic_rewards(), self._model_next_states(untried_next)
        q, values, self._policy = self._solve(rewards, next_states, self._policy, self._plan_values if warm else None)
        self._plan_q, self._plan_values = q, values

    def _exploit_table(self) -> np.ndarray:
        if self._exploit_stale:
            rewards = np.where(self._tried(), self.sample_means(), -self.settings.reward_bound)
            next_states = self._model_next_states(self._self_loops)
            q, _, self._exploit_policy = self._solve(rewards, next_states, self._exploit_policy, None)
            self._exploit_q = q
            self._exploit_stale = False
        return self._exploit_q

    # ----- Agent hooks --------------------------------------------------------------------------
    def _choose(self, state: int, legal: np.ndarray) -> int:
        return self._argmax(self._plan_q[state], legal)

    def _greedy_table(self) -> np.ndarray:
        return self._exploit_table()

    def q_values(self) -> np.ndarray:
        """(n_states, n_actions) read-only view of the optimistic plan's Q (what the agent acts on)."""
        view = self._plan_q.view()
        view.flags.writeable = False
        return view

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        first = bool(self._counts[state, action] == 0)
        old_mean = 0.0 if first else self._reward_sums[state, action] / self._counts[state, action]
        if not first and self._next_states[state, action] != next_state:
            self.move_surprises += 1
        self._next_states[state, action] = next_state
        self._terminal_moves[state, action] = int(terminated)
        self._counts[state, action] += 1
        self._reward_sums[state, action] += reward
        new_mean = self._reward_sums[state, action] / self._counts[state, action]
        self._learn_model(state, action, first, old_mean, new_mean)
        self._exploit_stale = True
        if self._replans(first):
            self._plan()

    def exploration_level(self) -> float:
        """Fraction of legal pairs never tried (states never seen count with all actions)."""
        legal = self._legal_masks != 0
        return float((legal & ~self._tried()).sum() / legal.sum())
