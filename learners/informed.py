"""The protocol's floor: an agent told every pair's mean reward by the task, which plans on those means (and on
its own tried pairs' sample means) with linucb's planner, and exploits that plan from its first decision. What
it needs to pass an evaluation is the least any learner can need.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from learners.linucb import LinUCB, LinUCBSettings
from learners.settings import check_label, setting


@dataclasses.dataclass(frozen=True)
class InformedSettings(LinUCBSettings):
    """The hyperparameters of `Informed`: linucb's (``gamma`` and ``replan_every`` shape its plan; ``beta``,
    ``ridge`` and ``prior_noise`` only a ridge fit it never plans on), told means instead of features."""

    feature_set: str = setting(
        "onehot",
        check_label,
        "the name of the told means: a task's matrix whose first feature is each pair's mean reward (the "
        'crawler\'s "true_reward", the oracle\'s measured model), or "onehot", which tells nothing (every mean 0).',
        'Default "onehot", the only matrix a learner builds itself; the crawler gives "true_reward".',
    )


class Informed(LinUCB):
    """An agent told the mean reward of every (state, action) pair: the floor of what learning can need.

    The task gives the means as the first feature of its feature matrix (any ``feature_set`` but "onehot",
    which tells nothing: every mean is then 0). The agent plans, as
    `LinUCB` does, on a deterministic model: each pair's told mean, or its own sample mean once tried (what it
    earns in the agent's own gait), and the move model's next state. It explores nothing: its behaviour and its
    greedy actions are the same plan's, so its first evaluation already runs the best gait the means describe.

    Hyperparameters: `InformedSettings`.
    """

    name: ClassVar[str] = "informed"
    settings_class: ClassVar[type[InformedSettings]] = InformedSettings
    settings: InformedSettings

    def _after_load(self) -> None:
        super()._after_load()
        told = self.settings.feature_set != "onehot"
        self._told_means = self._features[:, :, 0] if told else np.zeros((self.n_states, self.n_actions))

    def optimistic_rewards(self) -> np.ndarray:
        """(n_states, n_actions) rewards the agent plans on: sample means where tried, else the told means."""
        tried = self._tried()
        return np.where(tried, self._reward_sums / np.maximum(self._counts, 1), self._told_means)

    def _greedy_table(self) -> np.ndarray:
        return self._plan_q
