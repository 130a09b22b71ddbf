"""Sparse next-state counts N(s, a, s') for the agents that keep a model (rmax, lspi): only the transitions
seen are stored, as three parallel arrays sorted by (pair, next state), so memory grows with what was seen
(one entry per pair on a deterministic task), never as states x actions x states.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from learners.base import LearnerConfigError

# The next state recorded for a transition that ended the episode (``terminated``): it leads nowhere.
TERMINAL = -1
TRANSITION_ARRAYS = ("transition_pairs", "transition_next_states", "transition_counts")


class SparseTransitions:
    """Mixin of an `Agent` that counts next states sparsely.

    ``_transition_pairs`` holds the flat pair ``state * n_actions + action``, ``_transition_next_states`` the
    next state (`TERMINAL` for a terminated transition) and ``_transition_counts`` how often (>= 1), sorted by
    (pair, next state) with no repeats. All three are checkpointed (list `TRANSITION_ARRAYS` in the agent's
    ``_array_names`` and ``_variable_length_arrays``); a sorted key of each entry is derived, for lookups.
    """

    _variable_length_arrays: ClassVar[frozenset[str]] = frozenset(TRANSITION_ARRAYS)
    n_states: int
    n_actions: int

    def _reset_transitions(self) -> None:
        self._transition_pairs = np.zeros(0, dtype=np.int64)
        self._transition_next_states = np.zeros(0, dtype=np.int64)
        self._transition_counts = np.zeros(0, dtype=np.int64)
        self._index_transitions()

    def _index_transitions(self) -> None:
        """Rebuild the derived sort keys (after a checkpoint is loaded)."""
        self._transition_keys = self._transition_pairs * (self.n_states + 1) + (self._transition_next_states + 1)

    def _count_transition(self, pair: int, next_state: int) -> None:
        """N(pair, next_state) += 1; a first occurrence is inserted in sorted place (once per entry, O(entries))."""
        key = pair * (self.n_states + 1) + next_state + 1
        index = int(np.searchsorted(self._transition_keys, key))
        if index < self._transition_keys.size and self._transition_keys[index] == key:
            self._transition_counts[index] += 1
            return

        def inserted(array: np.ndarray, value: int) -> np.ndarray:
            return np.concatenate((array[:index], np.array([value], dtype=np.int64), array[index:]))

        self._transition_keys = inserted(self._transition_keys, key)
        self._transition_pairs = inserted(self._transition_pairs, pair)
        self._transition_next_states = inserted(self._transition_next_states, next_state)
        self._transition_counts = inserted(self._transition_counts, 1)

    def transition_entries(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pairs, next states, counts): read-only views of the sparse N(s, a, s'), sorted by (pair, next state)."""
        views = (self._transition_pairs.view(), self._transition_next_states.view(), self._transition_counts.view())
        for view in views:
            view.flags.writeable = False
        return views

    def _check_transitions(self, state: object, exact: bool) -> None:
        """A checkpoint's sparse counts: the three arrays 1-D and of one length, pairs and next states in range,
        counts >= 1, entries sorted with no repeats, and N(s, a) equal to (``exact``) or at least the sum of its
        entries; run before anything is loaded."""
        arrays = state.get("arrays") if isinstance(state, Mapping) else None
        if not isinstance(arrays, dict) or not {"counts", *TRANSITION_ARRAYS} <= set(arrays):
            return  # the base class reports the missing arrays
        pairs, next_states, counts = (np.asarray(arrays[key]) for key in TRANSITION_ARRAYS)
        visits = np.asarray(arrays["counts"])
        n_pairs = self.n_states * self.n_actions
        if pairs.ndim != 1 or pairs.shape != next_states.shape or pairs.shape != counts.shape:
            raise LearnerConfigError("checkpoint transition arrays must be 1-D and of one length")
        if visits.shape != (self.n_states, self.n_actions) or pairs.size == 0:
            return  # the base class reports a mis-shaped counts table; no entries need no more checks
        if any(array.dtype.kind not in "iu" for array in (pairs, next_states, counts)):
            raise LearnerConfigError("checkpoint transition arrays must hold integers")
        if pairs.min() < 0 or pairs.max() >= n_pairs:
            raise LearnerConfigError(f"checkpoint transition pairs must be in [0, {n_pairs})")
        if next_states.min() < TERMINAL or next_states.max() >= self.n_states:
            raise LearnerConfigError(f"checkpoint transition next states must be in [{TERMINAL}, {self.n_states})")
        if counts.min() < 1:
            raise LearnerConfigError("checkpoint transition counts must be >= 1 (entries never seen are not stored)")
        pairs = pairs.astype(np.int64)  # in range, so exact
        keys = pairs * (self.n_states + 1) + next_states.astype(np.int64) + 1
        if (np.diff(keys) <= 0).any():
            raise LearnerConfigError("checkpoint transition entries must be sorted by (pair, next state), no repeats")
        flat = visits.reshape(-1)
        # In floats first, so that the exact integer sums below cannot overflow.
        rough = np.bincount(pairs, weights=counts.astype(np.float64), minlength=n_pairs)
        if (rough > 2.0 * np.maximum(flat.astype(np.float64), 1.0)).any():
            raise LearnerConfigError("checkpoint counts and transition counts do not add up")
        sums = np.zeros(n_pairs, dtype=np.int64)
        np.add.at(sums, pairs, counts.astype(np.int64))
        if (sums != flat).any() if exact else (sums > flat).any():
            raise LearnerConfigError("checkpoint counts and transition counts do not add up")
