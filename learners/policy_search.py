"""Hill-climbing policy search over the weights of a linear Q-function: a short approximate Q-learning phase,
then perturb a few weights, run the greedy policy they give, keep the change if it earned more and revert it
if not. Every decision spent evaluating is a decision of the agent, so its cost compares with any learner's.
"""

from __future__ import annotations

from functools import partial
from typing import ClassVar

import numpy as np

from learners.base import Checker, check_int, check_real
from learners.linear import ApproxQAgent, FeatureAgent


class PolicySearchAgent(ApproxQAgent):
    """Approximate Q-learning for ``learn_decisions``, then hill climbing on its weights by executed reward.

    After the learning phase the agent acts greedily on candidate weights, one window of decisions each, and
    scores a window by its mean reward over whole loops of the policy. A window starts where the last one
    left the task (a continuing task), so it first settles: it runs the policy until a state repeats, which
    in a task with deterministic moves means the policy has entered its loop, of some length L. It then
    scores the fewest whole loops that cover ``evaluation_decisions`` decisions. A window that counts part
    of a loop mismeasures the gait by up to a loop's swing over the window (the same rule as the
    crawler's greedy evaluation); one that starts off the loop adds the transient. If no state repeats
    within ``settle_decisions``, the window scores ``evaluation_decisions`` decisions from there.

    The first window scores the learnt weights. Each later window scores the best weights so far with
    ``weights_per_step`` of them perturbed by Gaussian noise of ``perturbation`` times the mean magnitude of
    the nonzero weights, redrawn (up to ``REDRAWS`` times) while the greedy policy on the states seen stays
    the same, since a window on an unchanged policy learns nothing. The candidate is kept if it scored more
    than the best and the window visited every state where its greedy action differs from the best's, else
    dropped: a change the window never met was not scored, yet the policy run from another start meets it
    (on the crawler, from the middle state, three of ten seeds fell from 74-89 % of the optimum to 0-4 %
    without this rule). The best weights are re-scored every ``rescore_every`` windows and the
    score kept is the mean, so one lucky window cannot lock the search. Greedy actions use the best weights.

    The policy is what is optimised, not a fit to values: a gait a Q-function ranks wrongly can still be
    found, and nothing stops the search from beating a yardstick taken from a model.

    Arguments (``features`` positional, the rest keyword-only; ``seed`` as for ``Agent``; ``feature_set``,
    ``alpha``, ``gamma``, ``k``, ``reward_bound``, ``epsilon`` as for ``ApproxQAgent``, used in the learning
    phase):
        learn_decisions: decisions of approximate Q-learning before the search, >= 0. Default 1000: on the
            crawler approx has a forward gait well below the optimum by then (about 70-80 %), which leaves the
            search a gap to close.
        settle_decisions: most decisions at the start of a window spent finding the loop, >= 0 (0 scores
            from the first decision). Default 50: a crawler gait's transient and first loop fit in it.
        evaluation_decisions: scored decisions per window at least, >= 1. Default 30: two or more loops of a
            crawler gait.
        weights_per_step: weights perturbed per candidate, >= 1. Default 4: a few, as in the lecture's hill
            climbing on feature weights.
        perturbation: noise scale relative to the mean nonzero weight magnitude, > 0. Default 0.5.
        rescore_every: windows between re-scorings of the best weights, >= 1. Default 5.
    """

    # Perturbations drawn per candidate at most while the greedy policy stays the same.
    REDRAWS: ClassVar[int] = 10
    name: ClassVar[str] = "search"
    _array_names: ClassVar[tuple[str, ...]] = (
        *ApproxQAgent._array_names,
        "best_weights",
        "search_scores",
        "window_states",
        "window_visits",
    )
    _scalar_names: ClassVar[tuple[str, ...]] = (
        *ApproxQAgent._scalar_names,
        "window_decisions",
        "scored_target",
        "windows",
    )
    _hyperparameter_checks: ClassVar[dict[str, Checker]] = {
        **ApproxQAgent._hyperparameter_checks,
        "learn_decisions": partial(check_int, low=0),
        "settle_decisions": partial(check_int, low=0),
        "evaluation_decisions": partial(check_int, low=1),
        "weights_per_step": partial(check_int, low=1),
        "perturbation": partial(check_real, low=0.0, high=1e6, low_open=True),
        "rescore_every": partial(check_int, low=1),
    }

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        features: np.ndarray | None = None,
        /,
        *,
        seed: int | None = None,
        feature_set: str = "onehot",
        alpha: float = 0.5,
        gamma: float = 0.9,
        k: float | None = None,
        reward_bound: float = 1.0,
        epsilon: float = 0.0,
        learn_decisions: int = 1000,
        settle_decisions: int = 50,
        evaluation_decisions: int = 30,
        weights_per_step: int = 4,
        perturbation: float = 0.5,
        rescore_every: int = 5,
    ) -> None:
        FeatureAgent.__init__(self, n_states, n_actions, features, locals(), seed=seed)
        self._best_weights = self._weights.copy()
        # [best score, its number of scorings (0: none yet), reward summed in the current window]
        self._search_scores = np.zeros(3)
        self._window_states = np.full(self.settle_decisions, -1, dtype=np.int64)  # the settling part's states
        self._window_visits = np.zeros(self.n_states, dtype=np.int64)  # decisions from each state this window
        self.window_decisions = 0
        self.scored_target = 0  # decisions this window scores; 0 while it settles
        self.windows = 0

    @property
    def searching(self) -> bool:
        return self.decisions >= self.learn_decisions

    def _choose(self, state: int, legal: np.ndarray) -> int:
        if not self.searching:
            return super()._choose(state, legal)
        return self._argmax(self._values(state), legal)

    def _greedy_table(self) -> np.ndarray:
        if not self.searching:
            return super()._greedy_table()
        return self._features @ self._best_weights

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        if not self.searching:
            super()._learn(state, action, reward, next_state, next_legal, terminated)
            if self.decisions + 1 == self.learn_decisions:  # the learnt weights start the search
                self._best_weights = self._weights.copy()
            return
        self._counts[state, action] += 1
        self._window_visits[state] += 1
        if self.scored_target == 0 and self.settle_decisions == 0:
            self.scored_target = self.evaluation_decisions
        self.window_decisions += 1
        if self.scored_target == 0:
            self._settle(state, next_state if next_legal is not None else -1)
            return
        self._search_scores[2] += reward
        if self.window_decisions == self.settle_decisions + self.scored_target:
            self._end_window()

    def _settle(self, state: int, next_state: int) -> None:
        """Record the settling part's states; once the next state repeats one, score whole loops from it."""
        step = self.window_decisions - 1
        if step < self.settle_decisions:
            self._window_states[step] = state
        repeats = np.flatnonzero(self._window_states[: step + 1] == next_state) if next_state >= 0 else []
        if len(repeats):
            loop = step + 1 - int(repeats[0])
            self.scored_target = loop * -(-self.evaluation_decisions // loop)
        elif self.window_decisions >= self.settle_decisions:
            self.scored_target = self.evaluation_decisions
        else:
            return
        # Scoring starts now: count the window from here, so it ends after scored_target more decisions.
        self.window_decisions = self.settle_decisions

    def _end_window(self) -> None:
        best, scorings, total = self._search_scores
        score = total / self.scored_target
        rescoring = self.windows == 0 or np.array_equal(self._weights, self._best_weights)
        if rescoring:  # the best weights themselves: average their scores
            best = score if scorings == 0 else (best * scorings + score) / (scorings + 1)
            scorings += 1
        elif scorings == 0 or (score > best and self._changes_were_seen()):
            self._best_weights, best, scorings = self._weights.copy(), score, 1.0
        self.windows += 1
        self.window_decisions = 0
        self.scored_target = 0
        self._window_states[:] = -1
        self._window_visits[:] = 0
        self._search_scores[:] = (best, scorings, 0.0)
        self._weights = self._best_weights.copy()
        if self.windows % self.rescore_every != 0:
            self._perturb()
        self._q_stale = True

    def _changes_were_seen(self) -> bool:
        """Whether every state where the candidate's greedy action differs from the best's was visited in
        this window: a change elsewhere was never scored, and the policy run from another start meets it."""
        seen = np.flatnonzero(self._seen_states)
        changed = seen[self._greedy_on(seen, self._weights) != self._greedy_on(seen, self._best_weights)]
        return bool((self._window_visits[changed] > 0).all())

    def _perturb(self) -> None:
        nonzero = np.abs(self._best_weights[self._best_weights != 0])
        scale = self.perturbation * (float(nonzero.mean()) if nonzero.size else 1e-3)
        seen = np.flatnonzero(self._seen_states)
        best_policy = self._greedy_on(seen, self._best_weights)
        size = min(self.weights_per_step, self._weights.size)
        for _ in range(self.REDRAWS):
            self._weights = self._best_weights.copy()
            chosen = self.rng.choice(self._weights.size, size=size, replace=False)
            self._weights[chosen] += self.rng.normal(0.0, scale, size=size)
            if not np.array_equal(self._greedy_on(seen, self._weights), best_policy):
                break

    def _greedy_on(self, states: np.ndarray, weights: np.ndarray) -> np.ndarray:
        values = self._features[states] @ weights
        return np.argmax(np.where(self._legal_masks[states] != 0, values, -np.inf), axis=1)

    def exploration_level(self) -> float:
        """The learning phase's mean bonus, then the best window's score (mean reward per decision)."""
        if not self.searching:
            return super().exploration_level()
        return float(self._search_scores[0]) if self._search_scores[1] > 0 else 0.0
