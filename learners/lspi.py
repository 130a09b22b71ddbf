"""Least-squares policy iteration over features: LSTD-Q on every sample so far (kept as counts, next states
sparsely), solved in pair space through the feature kernel or in feature space, whichever is smaller, with
greedy improvement and an optional optimistic prior.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from functools import partial
from typing import Any, ClassVar

import numpy as np

from learners.feature_agent import FeatureAgent, FeatureSettings
from learners.settings import (
    DISCOUNT,
    POSITIVE_COUNT,
    SCALE,
    BonusScale,
    check_bonus_scale,
    check_real,
    positive,
    setting,
)
from learners.transitions import TRANSITION_ARRAYS, SparseTransitions

# Sums of outer products of sparse feature rows are scattered in chunks of about this many (row, column) terms
# (~50 MB of temporaries); rows that are more than a quarter nonzero on average go to BLAS instead, in blocks
# of this many entries (~16 MB).
OUTER_TERMS_PER_CHUNK = 400_000
DENSE_BLOCK_ENTRIES = 2_000_000


@dataclasses.dataclass(frozen=True)
class LSPISettings(BonusScale, FeatureSettings):
    """The hyperparameters of `LSPI`."""

    bonus_fraction: ClassVar[int] = 12
    gamma: float = setting(
        0.95,
        DISCOUNT,
        "discount in [0, 1).",
        "Default 0.95: on the crawler (tiles and kinematic features, seeds 100-101) γ = 0.99 did not settle on a gait "
        "within 1,000 decisions, while 0.95 was stable at 90 % of the optimum after 275-300; its best gait is 95 % of "
        "the optimum.",
    )
    ridge: float = setting(
        1e-3,
        positive(1e6),
        "λ of the ridge term, > 0, in units of one sample.",
        "Default 0.001: it only makes the system well posed where features have no samples yet.",
    )
    prior: float = setting(
        0.0,
        partial(check_real, low=0.0, high=1e6),
        "weight of each never-tried pair's optimistic virtual sample, >= 0 (0 turns it off).",
        "Default 0.0: with features shared between pairs the virtual samples kept Q high on the pairs already tried, "
        "and the crawler never moved; with one-hot features 1.0 makes this R-max.",
    )
    reward_bound: float = setting(
        1.0, SCALE, "R_max, an upper bound on |reward| of one step, > 0.", "Default 1.0; set it from the task."
    )
    k: float | None = setting(
        None,
        check_bonus_scale,
        "scale of the acting bonus, >= 0.",
        "Default None, meaning reward_bound / (12 * (1 - gamma)), a third of explore's: on the crawler the full "
        "quarter explored on (regret 7.7-8.0 m against 2.8 m after 1,000 decisions) and a sixth of it settled on a "
        "49-74 % gait.",
    )
    refit_every: int = setting(
        10,
        POSITIVE_COUNT,
        "decisions between solves, >= 1.",
        "Default 10, so solving stays a small part of a decision.",
    )
    policy_rounds: int = setting(
        3,
        POSITIVE_COUNT,
        "solves per refit at most, >= 1.",
        "Default 3: warm-started from the last policy, few are needed.",
    )


class LSPI(SparseTransitions, FeatureAgent):
    """Least-squares policy iteration: LSTD-Q on every sample so far, then greedy improvement.

    The samples are kept as counts (N(s,a), the reward sums, and N(s,a,s') sparsely: one entry per transition
    seen, ``learners.transitions``), so memory does not grow with the run. Every ``refit_every`` decisions the
    weights solve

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
    ``q_values`` returns the Q the agent acts on (without the acting bonus). Each solve (``lstd_weights``) is in
    pair space, through the kernel Φ Φᵀ, while there are no more (state, action) pairs than features (its cost
    then does not grow with the features; the crawler's default grids), else in feature space, built from the
    nonzero entries of φ. Either way memory is at most that of the features, O(S·A·d): never S·A·S.

    Hyperparameters: `LSPISettings`.
    """

    name: ClassVar[str] = "lspi"
    _array_names: ClassVar[tuple[str, ...]] = (
        *FeatureAgent._array_names,
        "reward_sums",
        *TRANSITION_ARRAYS,
        "exploit_weights",
    )
    # The exploiting solve is warm-started from its last weights, so both are checkpointed: a resumed run
    # solves from where the interrupted one would have.
    _scalar_names: ClassVar[tuple[str, ...]] = (*FeatureAgent._scalar_names, "exploit_stale")
    settings_class: ClassVar[type[LSPISettings]] = LSPISettings
    settings: LSPISettings

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:
        super()._build(features, move_model)
        self._reward_sums = np.zeros((self.n_states, self.n_actions), dtype=np.float64)
        self._reset_transitions()
        self._exploit_weights = np.zeros_like(self._weights)

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """As `FeatureAgent.load_state_dict`, and the sparse counts must be well formed, with N(s,a) at least the
        sum over s' of N(s,a,s') (terminated transitions have no next state)."""
        self._check_transitions(state, exact=False)
        super().load_state_dict(state)
        self._index_transitions()

    def lstd_system(self, policy: np.ndarray, prior: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) of LSTD-Q for ``policy`` (one action per state) on the samples so far: w = A⁻¹ b.

        ``prior`` weighs the virtual samples of never-tried pairs (default: the ``prior`` hyperparameter).
        """
        weight, targets = self._sample_weights(prior)
        n_features = self._features.shape[2]
        active = np.flatnonzero(weight > 0)
        # Σ w φφᵀ over the pairs with a sample, minus γ Σ N(s,a,s') φ(s,a) φ(s', π(s'))ᵀ over the entries seen.
        a_matrix = self._outer_sum(active, active, weight[active])
        pairs, next_states, counts = self.transition_entries()
        next_pairs = next_states * self.n_actions + policy[next_states]
        a_matrix -= self.settings.gamma * self._outer_sum(pairs, next_pairs, counts.astype(np.float64))
        a_matrix[np.diag_indices(n_features)] += self.settings.ridge
        return a_matrix, self._features.reshape(-1, n_features).T @ targets

    def _outer_sum(self, left: np.ndarray, right: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Σ_i weights[i] φ(left[i]) φ(right[i])ᵀ over flat pair indices, from φ's nonzero entries alone (the
        crawler's tiles have a few per pair), scattered in chunks so the terms never all sit in memory."""
        n_features = self._features.shape[2]
        if self._dense_rows:
            flat = self._features.reshape(-1, n_features)
            block = max(1, DENSE_BLOCK_ENTRIES // n_features)
            product = np.zeros((n_features, n_features))
            for start in range(0, left.size, block):
                rows = slice(start, start + block)
                product += flat[left[rows]].T @ (weights[rows, None] * flat[right[rows]])
            return product
        total = np.zeros(n_features * n_features)
        lengths = self._row_lengths[left] * self._row_lengths[right]
        ends = np.cumsum(lengths)
        start = 0
        while start < left.size:
            stop = max(start + 1, int(np.searchsorted(ends, ends[start] - lengths[start] + OUTER_TERMS_PER_CHUNK)))
            indices, values = self._row_products(left[start:stop], right[start:stop], weights[start:stop])
            total += np.bincount(indices, weights=values, minlength=total.size)
            start = stop
        return total.reshape(n_features, n_features)

    def _row_products(self, left: np.ndarray, right: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(flat d x d index, value) of every product of a nonzero of φ(left[i]) with one of φ(right[i])."""
        starts, lengths = self._row_starts, self._row_lengths
        # Term t of pair i: the k-th nonzero of the left row with the m-th of the right one, t = k · len(right) + m.
        per_pair = lengths[left] * lengths[right]
        pair = np.repeat(np.arange(left.size), per_pair)
        term = np.arange(pair.size) - np.repeat(np.cumsum(per_pair) - per_pair, per_pair)
        k, m = np.divmod(term, lengths[right][pair])
        first, second = starts[left][pair] + k, starts[right][pair] + m
        n_features = self._features.shape[2]
        index = self._nonzero_columns[first] * n_features + self._nonzero_columns[second]
        return index, weights[pair] * self._nonzero_values[first] * self._nonzero_values[second]

    def _sample_weights(self, prior: float | None) -> tuple[np.ndarray, np.ndarray]:
        """Per flat pair: the weight of its φφᵀ term (visits, plus (1 - γ) · prior for a never-tried legal pair)
        and its target sum (reward sum, plus prior · R_max for that virtual sample)."""
        prior = self.settings.prior if prior is None else prior
        counts = self._counts.reshape(-1).astype(np.float64)
        virtual = prior * ((counts == 0) & (self._legal_masks.reshape(-1) != 0))
        return counts + (1.0 - self.settings.gamma) * virtual, self._reward_sums.reshape(
            -1
        ) + virtual * self.settings.reward_bound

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
        """The LSTD-Q weights for ``policy``: A⁻¹ b of ``lstd_system``, solved in the smaller of two spaces.

        With A = Φᵀ C + λI and b = Φᵀ r̃ (C the sample-weighted φ - γ φ'_π rows), the push-through identity
        gives w = Φᵀ (C Φᵀ + λI)⁻¹ r̃: a system over the (state, action) pairs with a sample or a virtual
        one, through the kernel K = Φ Φᵀ, whatever the number of features. Pairs with neither have x = 0.
        With more pairs than features, A w = b itself is the smaller system, and is solved instead.
        """
        weight, targets = self._sample_weights(prior)
        active = np.flatnonzero(weight > 0)
        n_features = self._features.shape[2]
        if active.size == 0:
            return np.zeros(n_features)
        if self._kernel is None:
            system, vector = self.lstd_system(policy, prior)
            return self._solve_system(system, vector)
        # Σ_s' N(s,a,s') K[(s', π(s')), active] for each pair with an entry, gathered from the sparse counts.
        pairs, next_states, counts = self.transition_entries()
        next_kernel = counts[:, None] * self._kernel[np.ix_(next_states * self.n_actions + policy[next_states], active)]
        system = weight[active, None] * self._kernel[np.ix_(active, active)]
        if pairs.size:
            starts = np.flatnonzero(np.diff(pairs, prepend=-1))
            rows = np.searchsorted(active, pairs[starts])  # a pair with an entry has a sample, so is active
            system[rows] -= self.settings.gamma * np.add.reduceat(next_kernel, starts, axis=0)
        system[np.diag_indices(active.size)] += self.settings.ridge
        return self._features.reshape(-1, n_features)[active].T @ self._solve_system(system, targets[active])

    @staticmethod
    def _solve_system(system: np.ndarray, vector: np.ndarray) -> np.ndarray:
        try:
            return np.linalg.solve(system, vector)
        except np.linalg.LinAlgError:
            return np.linalg.lstsq(system, vector, rcond=None)[0]

    def _after_load(self) -> None:
        super()._after_load()
        flat = self._features.reshape(self.n_states * self.n_actions, -1)
        # Derived from the features, not checkpointed: the kernel while it is no larger than the features
        # (pairs <= features), and φ's nonzero entries row by row, for the feature-space sums.
        self._kernel = flat @ flat.T if flat.shape[0] <= flat.shape[1] else None
        rows, self._nonzero_columns = np.nonzero(flat)
        self._nonzero_values = flat[rows, self._nonzero_columns]
        self._row_lengths = np.bincount(rows, minlength=flat.shape[0])
        self._row_starts = np.cumsum(self._row_lengths) - self._row_lengths
        self._dense_rows = rows.size > 0.25 * flat.size

    def _start(self) -> None:
        self._solve()

    def _policy_iteration(self, weights: np.ndarray, prior: float, supported: bool = False) -> np.ndarray:
        """Up to ``policy_rounds`` LSTD-Q solves, each for the policy greedy in the last weights."""
        policy = self._greedy_in(self._features @ weights, supported)
        for _ in range(self.settings.policy_rounds):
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
        self._weights = self._policy_iteration(self._weights, self.settings.prior)
        self._q_stale = True
        self.exploit_stale = True

    def _greedy_table(self) -> np.ndarray:
        """Q fitted without the virtual samples: what is known, not what might be (as rmax's exploiting plan)."""
        if self.exploit_stale:
            self._exploit_weights = self._policy_iteration(self._exploit_weights, 0.0, supported=True)
            self.exploit_stale = False
        return self._prefer_tried(self._features @ self._exploit_weights)

    def _choose(self, state: int, legal: np.ndarray) -> int:
        values = self._optimistic(state) if self.settings.bonus_scale > 0.0 else self._values(state)
        return self._argmax(values, legal)

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        self._count_features(state, action)
        self._reward_sums[state, action] += reward
        if not terminated:  # a terminal next state bootstraps nothing: it adds no φ' term
            self._count_transition(state * self.n_actions + action, next_state)
        self.exploit_stale = True
        if (self.decisions + 1) % self.settings.refit_every == 0:
            self._solve()
