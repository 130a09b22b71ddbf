"""Least-squares policy iteration over features: LSTD-Q on every sample so far (kept as counts), solved in
pair space through the feature kernel, with greedy improvement and an optional optimistic prior.
"""

from __future__ import annotations

from functools import partial
from typing import Any, ClassVar

import numpy as np

from learners.base import DISCOUNT, SCALE, Checker, LearnerConfigError, check_int, check_real
from learners.exploration import check_bonus_scale, resolve_bonus_scale
from learners.linear import FeatureAgent, check_label
from learners.model_based import MAX_MODEL_ENTRIES


class LSPIAgent(FeatureAgent):
    """Least-squares policy iteration: LSTD-Q on every sample so far, then greedy improvement.

    The samples are kept as counts (N(s,a), the reward sums, N(s,a,s')), so memory does not grow with the
    run. Every ``refit_every`` decisions the weights solve

        (Σ N(s,a) φ(φ - γ φ'_π)ᵀ + prior · Σ_unseen (1 - γ) φφᵀ + ridge · I) w = Σ φ R(s,a) + prior · Σ_unseen φ R_max

    where φ'_π averages φ(s', π(s')) over the observed next states and π is greedy in the current weights;
    one such solve is one policy-iteration round, and up to ``policy_rounds`` run while π changes. Each
    never-tried pair adds a virtual sample that says "worth R_max forever", the R-max idea in feature
    space: optimism about a pair is shared with the pairs that share its features (off by default: see
    ``prior``). ``act`` is the argmax of Q plus the feature-count bonus (as in ``approx``). Greedy actions use
    weights solved the same way without the virtual samples (what is known, as rmax's exploiting plan),
    recomputed when asked for after the samples changed, and keep to tried pairs wherever a state has one:
    the fit extrapolates to untried pairs, and on 17 x 25 buckets (seeds 100-101) a greedy policy that
    trusted that guess stalled at 3 % of the optimum where this one ran at 41 %; 9 x 13 was unchanged.
    ``q_values`` returns the Q the agent acts on (without the acting bonus). Each solve is in pair space
    (``lstd_weights``), so its cost does not grow with the number of features.

    Arguments (``features`` positional, the rest keyword-only; ``seed`` as for ``Agent``, ``feature_set`` as
    for ``FeatureAgent``):
        gamma: discount in [0, 1). Default 0.95: on the crawler (tiles and kinematic features, seeds 100-101)
            γ = 0.99 did not settle on a gait within 1,000 decisions, while 0.95 was stable at 90 % of the
            optimum after 275-300; its best gait is 95 % of the optimum.
        ridge: λ of the ridge term, > 0, in units of one sample. Default 0.001: it only makes the system
            well posed where features have no samples yet.
        prior: weight of each never-tried pair's optimistic virtual sample, >= 0 (0 turns it off). Default 0.0:
            with features shared between pairs the virtual samples kept Q high on the pairs already tried, and
            the crawler never moved; with one-hot features 1.0 makes this R-max.
        reward_bound: R_max, an upper bound on |reward| of one step, > 0. Default 1.0; set it from the task.
        k: scale of the acting bonus, >= 0. Default None, meaning ``reward_bound / (12 * (1 - gamma))``, a third of
            ``explore``'s: on the crawler the full quarter explored on (regret 7.7-8.0 m against 2.8 m after
            1,000 decisions) and a sixth of it settled on a 49-74 % gait.
        refit_every: decisions between solves, >= 1. Default 10, so solving stays a small part of a decision.
        policy_rounds: solves per refit at most, >= 1. Default 3: warm-started from the last policy, few are
            needed.
    """

    name: ClassVar[str] = "lspi"
    _array_names: ClassVar[tuple[str, ...]] = (
        *FeatureAgent._array_names,
        "reward_sums",
        "transition_counts",
        "exploit_weights",
    )
    # The exploiting solve is warm-started from its last weights, so both are checkpointed: a resumed run
    # solves from where the interrupted one would have.
    _scalar_names: ClassVar[tuple[str, ...]] = (*FeatureAgent._scalar_names, "exploit_stale")
    _hyperparameter_checks: ClassVar[dict[str, Checker]] = {
        "feature_set": check_label,
        "gamma": DISCOUNT,
        "ridge": partial(check_real, low=0.0, high=1e6, low_open=True),
        "prior": partial(check_real, low=0.0, high=1e6),
        "reward_bound": SCALE,
        "k": check_bonus_scale,
        "refit_every": partial(check_int, low=1),
        "policy_rounds": partial(check_int, low=1),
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
        gamma: float = 0.95,
        ridge: float = 1e-3,
        prior: float = 0.0,
        reward_bound: float = 1.0,
        k: float | None = None,
        refit_every: int = 10,
        policy_rounds: int = 3,
    ) -> None:
        pairs = n_states * n_actions if isinstance(n_states, int) and isinstance(n_actions, int) else 0
        entries = max(pairs * n_states, pairs * pairs)  # the transition counts and the pair kernel
        if entries > MAX_MODEL_ENTRIES:
            raise LearnerConfigError(
                f"n_states={n_states}, n_actions={n_actions} needs {entries:,} entries for its transition counts "
                f"and pair kernel, more than the dense limit {MAX_MODEL_ENTRIES:,}; use fewer states (coarser buckets)"
            )
        super().__init__(n_states, n_actions, features, locals(), seed=seed)
        self._reward_sums = np.zeros((self.n_states, self.n_actions), dtype=np.float64)
        self._transition_counts = np.zeros((self.n_states, self.n_actions, self.n_states), dtype=np.int64)
        self._exploit_weights = np.zeros_like(self._weights)
        self._solve()

    def _resolve_hyperparameters(self, checked: dict[str, Any]) -> dict[str, Any]:
        return resolve_bonus_scale(checked, 12)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """As `FeatureAgent.load_state_dict`, and N(s,a) must be at least the sum over s' of N(s,a,s') (terminated
        transitions have no next state)."""
        self._check_transition_counts(state, exact=False)
        super().load_state_dict(state)

    def lstd_system(self, policy: np.ndarray, prior: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) of LSTD-Q for ``policy`` (one action per state) on the samples so far: w = A⁻¹ b.

        ``prior`` weighs the virtual samples of never-tried pairs (default: the ``prior`` hyperparameter).
        """
        weight, targets = self._sample_weights(prior)
        n_features = self._features.shape[2]
        phi = self._features.reshape(-1, n_features)
        # φ'_π of each pair, summed over its observed next states: N(s,a,s') @ φ(s', π(s')).
        next_phi = self._transition_counts.reshape(-1, self.n_states) @ self._features[np.arange(self.n_states), policy]
        a_matrix = phi.T @ (weight[:, None] * phi - self.gamma * next_phi)
        a_matrix[np.diag_indices(n_features)] += self.ridge
        return a_matrix, phi.T @ targets

    def _sample_weights(self, prior: float | None) -> tuple[np.ndarray, np.ndarray]:
        """Per flat pair: the weight of its φφᵀ term (visits, plus (1 - γ) · prior for a never-tried legal pair)
        and its target sum (reward sum, plus prior · R_max for that virtual sample)."""
        prior = self.prior if prior is None else prior
        counts = self._counts.reshape(-1).astype(np.float64)
        virtual = prior * ((counts == 0) & (self._legal_masks.reshape(-1) != 0))
        return counts + (1.0 - self.gamma) * virtual, self._reward_sums.reshape(-1) + virtual * self.reward_bound

    def _greedy_in(self, q: np.ndarray, supported: bool = False) -> np.ndarray:
        if supported:
            q = self._prefer_tried(q)
        return np.argmax(np.where(self._legal_masks != 0, q, -np.inf), axis=1)

    def _prefer_tried(self, q: np.ndarray) -> np.ndarray:
        """Q lowered by more than its range on the untried pairs of states that have a tried one, so a greedy
        step keeps to pairs with samples wherever the mask allows one: the fit extrapolates to the others."""
        tried = self._counts > 0
        untried = ~tried & tried.any(axis=1, keepdims=True)
        return q - (float(np.ptp(q)) + 1.0) * untried if untried.any() else q

    def lstd_weights(self, policy: np.ndarray, prior: float | None = None) -> np.ndarray:
        """The LSTD-Q weights for ``policy``: A⁻¹ b of ``lstd_system``, solved in pair space.

        With A = Φᵀ C + λI and b = Φᵀ r̃ (C the sample-weighted φ - γ φ'_π rows), the push-through identity
        gives w = Φᵀ (C Φᵀ + λI)⁻¹ r̃: a system over the (state, action) pairs with a sample or a virtual
        one, through the kernel K = Φ Φᵀ, whatever the number of features. Pairs with neither have x = 0.
        """
        weight, targets = self._sample_weights(prior)
        active = np.flatnonzero(weight > 0)
        n_features = self._features.shape[2]
        if active.size == 0:
            return np.zeros(n_features)
        next_pairs = np.arange(self.n_states) * self.n_actions + policy  # (s', π(s')) as flat pair indices
        transitions = self._transition_counts.reshape(-1, self.n_states)[active]
        system = weight[active, None] * self._kernel[np.ix_(active, active)]
        system -= self.gamma * (transitions @ self._kernel[np.ix_(next_pairs, active)])
        system[np.diag_indices(active.size)] += self.ridge
        try:
            dual = np.linalg.solve(system, targets[active])
        except np.linalg.LinAlgError:
            dual = np.linalg.lstsq(system, targets[active], rcond=None)[0]
        return self._features.reshape(-1, n_features)[active].T @ dual

    def _after_load(self) -> None:
        super()._after_load()
        flat = self._features.reshape(self.n_states * self.n_actions, -1)
        self._kernel = flat @ flat.T  # derived from the features, not checkpointed

    def _policy_iteration(self, weights: np.ndarray, prior: float, supported: bool = False) -> np.ndarray:
        """Up to ``policy_rounds`` LSTD-Q solves, each for the policy greedy in the last weights."""
        policy = self._greedy_in(self._features @ weights, supported)
        for _ in range(self.policy_rounds):
            solved = self.lstd_weights(policy, prior)
            if not np.isfinite(solved).all():  # never let a NaN into the weights: keep the last solve
                break
            weights = solved
            improved = self._greedy_in(self._features @ weights, supported)
            if np.array_equal(improved, policy):
                break
            policy = improved
        return weights

    def _solve(self) -> None:
        self._weights = self._policy_iteration(self._weights, self.prior)
        self._q_stale = True
        self.exploit_stale = True

    def _greedy_table(self) -> np.ndarray:
        """Q fitted without the virtual samples: what is known, not what might be (as rmax's exploiting plan)."""
        if self.exploit_stale:
            self._exploit_weights = self._policy_iteration(self._exploit_weights, 0.0, supported=True)
            self.exploit_stale = False
        return self._prefer_tried(self._features @ self._exploit_weights)

    def _choose(self, state: int, legal: np.ndarray) -> int:
        values = self._optimistic(state) if self.k > 0.0 else self._values(state)
        return self._argmax(values, legal)

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        self._count_features(state, action)
        self._reward_sums[state, action] += reward
        if not terminated:  # a terminal next state bootstraps nothing: it adds no φ' term
            self._transition_counts[state, action, next_state] += 1
        self.exploit_stale = True
        if (self.decisions + 1) % self.refit_every == 0:
            self._solve()
