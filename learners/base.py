"""The abstract tabular agent every learner builds on: argument checks, legal-action masks,
reproducible tie-breaking, counters, and checkpoints that survive JSON + ``np.savez``.
Loading a checkpoint checks every part of it before touching the agent (the tables in ``learners.tables``).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from numbers import Integral, Real
from typing import Any, ClassVar

import numpy as np

from learners.settings import JSONScalar, LearnerConfigError, Settings, check_int
from learners.tables import checked_table

# ``seed``, the one hyperparameter every agent takes outside its settings, documented as a `setting` is: its help,
# then the default and why (``learners.hyperparameter_docs`` lists it with the settings' fields).
SEED_HELP = "seed of ``self.rng``, the agent's only source of randomness (exploration and tie-breaking)."
SEED_WHY = "Default None, fresh entropy; pass an int to reproduce a run."

# Values this close to the maximum count as ties; exact ties (e.g. untouched initial values) are the
# common case, the slack only absorbs rounding noise from planning.
TIE_RTOL = 1e-12


class NonFiniteRewardError(ValueError):
    """``update`` got a NaN or infinite reward; raised before any table is touched."""


class InvalidMaskError(ValueError):
    """An action mask has the wrong shape or allows no action."""


class Agent(ABC):
    """A tabular agent over ``n_states`` integer states and ``n_actions`` integer actions.

    Arguments:
        n_states: number of states (>= 1); states are ``0 .. n_states - 1``.
        n_actions: number of actions (>= 1); masks are ``np.int8`` arrays of this length, 1 = legal.
        features: the (n_states, n_actions, n_features) feature matrix of an agent with ``uses_features``
            (None: one-hot); a tabular agent takes none.
        move_model: the task's predicted next states, (n_states, n_actions) ints, -1 for none, for an agent with
            ``uses_move_model``; others take none.
        settings: the hyperparameters, an instance of the class's ``settings_class`` (a frozen dataclass whose
            fields say each one's default, bounds and why). Default None: built from ``hyperparameters``.
        seed: ``SEED_HELP`` and ``SEED_WHY`` above.
        hyperparameters: the fields of ``settings_class`` by name, instead of ``settings`` (unknown names and
            values out of bounds raise LearnerConfigError).

    Legal actions are learnt from the masks the agent is shown: ``act`` records the mask of its
    state and ``update`` the mask of the next state. A state never shown has all actions assumed
    legal, so it is planned over optimistically rather than ignored.

    Subclasses set ``name`` and ``settings_class`` (and annotate ``settings`` with it, so that its fields are
    typed), and implement ``_choose`` (behaviour action), ``_greedy_table`` (values exploited by greedy
    actions), ``_learn`` and ``exploration_level``. Extra arrays listed in ``_array_names`` (attribute
    ``"_" + key``) and scalars in ``_scalar_names`` are checkpointed automatically. The constructor calls
    three hooks in turn: ``_build`` makes the tables, ``_after_load`` what derives from them (a loaded
    checkpoint runs it too) and ``_start`` a fresh agent's first plan.
    """

    name: ClassVar[str] = ""
    # True for agents built on a task's feature matrix (the constructor's third argument).
    uses_features: ClassVar[bool] = False
    # True for agents built with a task's move model (predicted next states) after their features.
    uses_move_model: ClassVar[bool] = False
    _array_names: ClassVar[tuple[str, ...]] = ("q", "counts", "legal_masks", "seen_states")
    _scalar_names: ClassVar[tuple[str, ...]] = ("decisions",)
    # Arrays of ``_array_names`` whose length (first axis) varies with what was learnt; the subclass checks them.
    _variable_length_arrays: ClassVar[frozenset[str]] = frozenset()
    settings_class: ClassVar[type[Settings]] = Settings
    settings: Settings

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        features: np.ndarray | None = None,
        move_model: np.ndarray | None = None,
        /,
        *,
        settings: Settings | None = None,
        seed: int | None = None,
        **hyperparameters: object,
    ) -> None:
        self.n_states = check_int("n_states", n_states, 1)
        self.n_actions = check_int("n_actions", n_actions, 1)
        if features is not None and not self.uses_features:
            raise LearnerConfigError(f"agent {self.name!r} is tabular and takes no feature matrix")
        if move_model is not None and not self.uses_move_model:
            raise LearnerConfigError(f"agent {self.name!r} takes no move model")
        self.settings = self._checked_settings(settings, hyperparameters)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.decisions = 0  # number of update() calls, i.e. transitions learnt from
        self._q = np.zeros((self.n_states, self.n_actions), dtype=np.float64)
        self._counts = np.zeros((self.n_states, self.n_actions), dtype=np.int64)
        # Unseen states: every action assumed legal until a mask says otherwise.
        self._legal_masks = np.ones((self.n_states, self.n_actions), dtype=np.int8)
        self._seen_states = np.zeros(self.n_states, dtype=np.int8)
        self._build(features, move_model)
        self._after_load()
        self._start()

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:  # noqa: B027 - optional
        """Hook: allocate the subclass's tables (``features`` and ``move_model`` as the constructor got them);
        what derives from them is computed by ``_after_load``, which the constructor calls next."""

    def _start(self) -> None:  # noqa: B027 - optional hook
        """Hook: a fresh agent's first plan or solve, after ``_after_load`` (a loaded agent has its own)."""

    # ----- hyperparameters -------------------------------------------------------------------
    @classmethod
    def _checked_settings(cls, settings: Settings | None, hyperparameters: Mapping[str, object]) -> Settings:
        if settings is None:
            return cls.settings_class.from_mapping(hyperparameters)
        if hyperparameters:
            raise LearnerConfigError(f"give {cls.__name__} settings or hyperparameters by name, not both")
        if type(settings) is not cls.settings_class:
            raise LearnerConfigError(
                f"{cls.__name__} takes {cls.settings_class.__name__}, got {type(settings).__name__}"
            )
        return settings

    def hyperparameters(self) -> dict[str, JSONScalar]:
        """The resolved hyperparameters (JSON-able), enough to rebuild the agent with ``cls(**...)``."""
        return self.settings.as_dict()

    # ----- masks and choices -----------------------------------------------------------------
    def _check_state(self, name: str, state: object) -> int:
        if type(state) is int and 0 <= state < self.n_states:  # the common case, without the slow ABC check
            return state
        if isinstance(state, bool) or not isinstance(state, Integral) or not 0 <= int(state) < self.n_states:
            raise ValueError(f"{name} must be an integer in [0, {self.n_states}), got {state!r}")
        return int(state)

    def _legal(self, action_mask: np.ndarray) -> np.ndarray:
        mask = np.asarray(action_mask)
        if mask.shape != (self.n_actions,):
            raise InvalidMaskError(f"action_mask must have shape ({self.n_actions},), got {mask.shape}")
        legal = mask != 0
        if not legal.any():
            raise InvalidMaskError("action_mask allows no action; a non-terminal state needs a legal one")
        return legal

    def _record_mask(self, state: int, legal: np.ndarray) -> None:
        self._legal_masks[state] = legal
        self._seen_states[state] = 1

    def _argmax(self, values: np.ndarray, legal: np.ndarray) -> int:
        """Index of the largest legal value; ties broken uniformly at random with ``self.rng``."""
        masked = np.where(legal, values, -np.inf)
        best = masked.max()
        ties = np.flatnonzero(masked >= best - TIE_RTOL * max(1.0, abs(best)))
        if ties.size == 1:
            return int(ties[0])
        return int(ties[self.rng.integers(ties.size)])

    def act(self, state: int, action_mask: np.ndarray) -> int:
        """Behaviour action in ``state`` (with exploration); always legal under ``action_mask``."""
        state = self._check_state("state", state)
        legal = self._legal(action_mask)
        self._record_mask(state, legal)
        return self._choose(state, legal)

    def greedy_action(self, state: int, action_mask: np.ndarray) -> int:
        """Exploiting action in ``state``; ties broken at random with the agent's RNG (reproducible)."""
        state = self._check_state("state", state)
        return self._argmax(self._greedy_table()[state], self._legal(action_mask))

    def greedy_policy(self, action_masks: np.ndarray) -> np.ndarray:
        """One greedy action per state for (n_states, n_actions) masks, ties to the lowest index.

        Uses no randomness, so evaluating a policy mid-training never perturbs the training run.
        """
        masks = np.asarray(action_masks)
        if masks.shape != (self.n_states, self.n_actions):
            raise InvalidMaskError(
                f"action_masks must have shape ({self.n_states}, {self.n_actions}), got {masks.shape}"
            )
        legal = masks != 0
        if not legal.any(axis=1).all():
            empty = np.flatnonzero(~legal.any(axis=1))
            raise InvalidMaskError(f"action_masks allow no action in states {empty[:10].tolist()}")
        masked = np.where(legal, self._greedy_table(), -np.inf)
        best = masked.max(axis=1, keepdims=True)
        ties = masked >= best - TIE_RTOL * np.maximum(1.0, np.abs(best))
        return np.argmax(ties, axis=1).astype(np.int64)  # argmax of booleans = first True

    # ----- learning ----------------------------------------------------------------------------
    def update(
        self, state: int, action: int, reward: float, next_state: int, next_mask: np.ndarray, terminated: bool = False
    ) -> None:
        """Learn from one transition; ``terminated=True`` means ``next_state`` is terminal (value 0).

        All checks run before anything changes, so a rejected call leaves the agent untouched.
        """
        state = self._check_state("state", state)
        next_state = self._check_state("next_state", next_state)
        if type(action) is not int and (isinstance(action, bool) or not isinstance(action, Integral)):
            raise ValueError(f"action must be an integer in [0, {self.n_actions}), got {action!r}")
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action must be an integer in [0, {self.n_actions}), got {action!r}")
        action = int(action)
        if not self._legal_masks[state, action]:
            raise InvalidMaskError(f"action {action} is illegal in state {state} under its last mask")
        if type(reward) is not float and (isinstance(reward, bool) or not isinstance(reward, Real)):
            raise NonFiniteRewardError(f"reward must be a finite number, got {reward!r}")
        if not math.isfinite(reward):
            raise NonFiniteRewardError(f"reward must be a finite number, got {reward!r}")
        terminated = bool(terminated)
        # A terminal next state needs no legal action (nothing is bootstrapped from it).
        next_legal = None if terminated else self._legal(next_mask)
        if next_legal is not None:
            self._record_mask(next_state, next_legal)
        self._learn(state, action, float(reward), next_state, next_legal, terminated)
        self.decisions += 1

    @abstractmethod
    def _choose(self, state: int, legal: np.ndarray) -> int:
        """Behaviour action among ``legal`` (a boolean array)."""

    @abstractmethod
    def _greedy_table(self) -> np.ndarray:
        """(n_states, n_actions) values whose legal argmax is the exploiting action."""

    @abstractmethod
    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        """Apply one checked transition; ``next_legal`` is None when ``terminated``."""

    @abstractmethod
    def exploration_level(self) -> float:
        """One scalar that tracks how much the agent still explores (meaning per agent)."""

    # ----- views ------------------------------------------------------------------------------
    def q_values(self) -> np.ndarray:
        """(n_states, n_actions) float64 read-only view of the action values the agent acts on."""
        view = self._q.view()
        view.flags.writeable = False
        return view

    def visit_counts(self) -> np.ndarray:
        """(n_states, n_actions) int64 read-only view of how often each pair was learnt from."""
        view = self._counts.view()
        view.flags.writeable = False
        return view

    # ----- warm starts -------------------------------------------------------------------------
    def warm_start(self, source: Agent) -> None:
        """Start from what ``source``, an agent of the same kind trained on another grid of the same task, learnt:
        called on a fresh agent before it trains. An agent that cannot carry its knowledge across grids keeps this
        default, which raises LearnerConfigError."""
        raise LearnerConfigError(f"agent {self.name!r} cannot start warm")

    # ----- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume bit-identically.

        ``config``, ``rng`` and the scalars are JSON-able; ``arrays`` are plain numeric arrays
        (copies) that load with ``np.load(..., allow_pickle=False)``.
        """
        state: dict[str, Any] = {
            "agent": self.name,
            "config": {"n_states": self.n_states, "n_actions": self.n_actions, **self.hyperparameters()},
            "arrays": {key: getattr(self, "_" + key).copy() for key in self._array_names},
            "rng": self.rng.bit_generator.state,
        }
        for key in self._scalar_names:
            value = getattr(self, key)
            state[key] = bool(value) if isinstance(value, (bool, np.bool_)) else int(value)
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a ``state_dict`` (hyperparameters, tables, RNG, counters) into this agent.

        Raises LearnerConfigError if the checkpoint is for another agent, other sizes, or has
        missing or mis-shaped arrays; checks run before anything is overwritten.
        """
        if not isinstance(state, Mapping):
            raise LearnerConfigError(f"state must be a dict from state_dict(), got {type(state).__name__}")
        required = ("agent", "config", "arrays", "rng", *self._scalar_names)
        missing = [key for key in required if key not in state]
        if missing:
            raise LearnerConfigError(f"checkpoint lacks {missing}; was it written by state_dict()?")
        if state["agent"] != self.name:
            raise LearnerConfigError(f"checkpoint is for agent {state['agent']!r}, cannot load into {self.name!r}")
        if not isinstance(state["config"], dict) or not isinstance(state["arrays"], dict):
            raise LearnerConfigError("checkpoint config and arrays must be mappings")
        for key in self._scalar_names:  # counters are non-negative ints, flags are bools
            value = state[key]
            if not isinstance(value, (bool, int, np.integer)) or (not isinstance(value, bool) and value < 0):
                raise LearnerConfigError(f"checkpoint scalar {key} must be a non-negative integer, got {value!r}")
        settings = self._checkpoint_settings(state["config"])
        restored = self._checkpoint_arrays(state["arrays"])
        rng = np.random.default_rng()
        try:
            rng.bit_generator.state = state["rng"]
        except (TypeError, ValueError, KeyError, OverflowError) as error:
            raise LearnerConfigError(f"checkpoint rng state is not a PCG64 state: {error}") from error
        self.settings = settings
        for key, array in restored.items():
            setattr(self, "_" + key, array)
        for key in self._scalar_names:
            setattr(self, key, state[key])
        self.rng = rng
        self._after_load()

    def _checkpoint_settings(self, checkpoint_config: Mapping[str, object]) -> Settings:
        """The settings a checkpoint's ``config`` holds, checked: the sizes must be this agent's, and the names
        exactly its hyperparameters."""
        config = dict(checkpoint_config)
        for key in ("n_states", "n_actions"):
            if config.get(key) != getattr(self, key):
                raise LearnerConfigError(
                    f"checkpoint has {key}={config.get(key)!r}, this agent has {getattr(self, key)}; "
                    f"build the agent with {key}={config.get(key)!r}"
                )
            del config[key]
        valid = set(self.settings_class.names())
        if set(config) != valid:
            raise LearnerConfigError(
                f"checkpoint hyperparameters {sorted(config)} do not match {type(self).__name__}'s {sorted(valid)}"
            )
        return self.settings_class.from_mapping(config)

    def _checkpoint_arrays(self, arrays: Mapping[str, object]) -> dict[str, np.ndarray]:
        """A checkpoint's tables as this agent's dtypes, each checked against the table it replaces."""
        if set(arrays) != set(self._array_names):
            raise LearnerConfigError(f"checkpoint arrays {sorted(arrays)} do not match {sorted(self._array_names)}")
        return {
            key: checked_table(
                key,
                arrays[key],
                getattr(self, "_" + key),
                key in self._variable_length_arrays,
                self.n_states,
                self.n_actions,
            )
            for key in self._array_names
        }

    def _after_load(self) -> None:  # noqa: B027 - optional hook, deliberately empty here
        """Hook to rebuild derived (not checkpointed) data after ``load_state_dict``."""

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> Agent:
        """Build an agent from a checkpoint; on ``Agent`` itself the class is found by ``state["agent"]``."""
        target: type[Agent] = cls
        if not cls.name:
            found = {sub.name: sub for sub in _subclasses(cls) if sub.name}
            if state.get("agent") not in found:
                raise LearnerConfigError(f"unknown agent {state.get('agent')!r}; known: {sorted(found)}")
            target = found[state["agent"]]
        config = dict(state.get("config", {}))
        try:
            agent = target._build_from_checkpoint(config, state)
        except (KeyError, TypeError) as error:
            raise LearnerConfigError(f"checkpoint config does not fit {target.__name__}: {error}") from error
        agent.load_state_dict(state)
        return agent

    @classmethod
    def _build_from_checkpoint(cls, config: dict[str, Any], state: dict[str, Any]) -> Agent:
        """A fresh agent of this class for a checkpoint's ``config`` (sizes and hyperparameters), to load into."""
        return cls(config.pop("n_states"), config.pop("n_actions"), **config)

    def __repr__(self) -> str:
        settings = ", ".join(f"{key}={value!r}" for key, value in self.hyperparameters().items())
        return f"{type(self).__name__}(n_states={self.n_states}, n_actions={self.n_actions}, {settings})"


def _subclasses(cls: type[Agent]) -> list[type[Agent]]:
    found = []
    for sub in cls.__subclasses__():
        found.append(sub)
        found.extend(_subclasses(sub))
    return found
