"""Hyperparameters as data: each agent declares one frozen dataclass of `Settings`, whose fields carry a default, a
check (bounds or choices), a one-sentence help and why the default is what it is. The CLI's flags, the checks, the
checkpoint metadata and the tables are all read from it; ``learners.hyperparameter_names`` and
``hyperparameter_docs`` list its fields.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from functools import partial
from numbers import Integral, Real
from typing import ClassVar, TypeVar

# What a hyperparameter may hold in a checkpoint or a table.
JSONScalar = str | int | float | bool | None


class LearnerConfigError(ValueError):
    """A hyperparameter or checkpoint is invalid; the message says what to change."""


def check_real(
    name: str,
    value: object,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Return ``value`` as a Python float, or raise LearnerConfigError naming the allowed interval."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise LearnerConfigError(f"{name} must be a finite number, got {value!r}")
    number = float(value)
    too_low = low is not None and (number <= low if low_open else number < low)
    too_high = high is not None and (number >= high if high_open else number > high)
    if too_low or too_high:
        left = "(" if low_open else "["
        right = ")" if high_open else "]"
        low_text = "-inf" if low is None else f"{low:g}"
        high_text = "inf" if high is None else f"{high:g}"
        raise LearnerConfigError(f"{name} must be in {left}{low_text}, {high_text}{right}, got {number:g}")
    return number


# Integer hyperparameters (counts of decisions, visits, rounds, edits) stay at most this: far above any run, and
# far from int64 overflow in the tables that count them.
MAX_INT_SETTING = 10**12


def check_int(name: str, value: object, low: int, high: int = MAX_INT_SETTING) -> int:
    """Return ``value`` as a Python int in [``low``, ``high``], or raise LearnerConfigError."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise LearnerConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    if not low <= int(value) <= high:
        raise LearnerConfigError(f"{name} must be an integer in [{low}, {high:.0e}], got {int(value):.3g}")
    return int(value)


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``choices``, or raise LearnerConfigError listing them."""
    if value not in choices:
        raise LearnerConfigError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return str(value)


def check_label(name: str, value: object) -> str:
    """A feature-set label: a short non-empty string (the task resolves it; the learner records it)."""
    if not isinstance(value, str) or not value or len(value) > 100:
        raise LearnerConfigError(f"{name} must be a non-empty string of at most 100 characters, got {value!r}")
    return value


# A hyperparameter check: ``check(name, value)`` returns the value to store or raises LearnerConfigError.
Checker = Callable[[str, object], JSONScalar]

# Value-scale hyperparameters (reward bounds, bonuses, initial values) stay within ±1e12: far above any task's
# values, and since 1 / (1 - gamma) <= 1e16 for a float gamma < 1, their products stay below 1e28, nowhere
# near float overflow, so no table can ever hold inf.
VALUE_LIMIT = 1e12
# The smallest a positive real hyperparameter (a bound, a ridge, a rate) may be: its reciprocal (1e12) times any
# value within ±VALUE_LIMIT stays below 1e24, so the arithmetic stays finite (a subnormal ridge made 1/λ inf).
SMALLEST_POSITIVE = 1e-12


def positive(high: float | None = None) -> Checker:
    """The check of a positive real hyperparameter: in [SMALLEST_POSITIVE, ``high``]."""
    return partial(check_real, low=SMALLEST_POSITIVE, high=high)


DISCOUNT: Checker = partial(check_real, low=0.0, high=1.0, high_open=True)
SCALE: Checker = positive(VALUE_LIMIT)
BONUS: Checker = partial(check_real, low=0.0, high=VALUE_LIMIT)
VALUE: Checker = partial(check_real, low=-VALUE_LIMIT, high=VALUE_LIMIT)
UNIT: Checker = partial(check_real, low=0.0, high=1.0)
STEP: Checker = positive(1.0)
POSITIVE_COUNT: Checker = partial(check_int, low=1)
COUNT: Checker = partial(check_int, low=0)


def check_bonus_scale(name: str, value: object) -> float | None:
    """``k`` is None (resolved from the reward bound) or in [0, VALUE_LIMIT], so that Q + bonus stays finite."""
    return None if value is None else check_real(name, value, 0.0, VALUE_LIMIT)


T = TypeVar("T")


def setting(default: T, check: Checker, help: str, why: str) -> T:
    """A field of a `Settings` dataclass: its default, its check, its ``help`` (one sentence, a flag's help) and
    ``why`` (the default and why it is what it is; `Settings.help` with ``full=True`` adds it after the help)."""
    return dataclasses.field(default=default, metadata={"check": check, "help": help, "why": why})


S = TypeVar("S", bound="Settings")


@dataclasses.dataclass(frozen=True)
class Settings:
    """The hyperparameters of one agent: a frozen dataclass whose fields are made with `setting`.

    Building one runs every field's check (values are stored as the check returns them, e.g. ints as floats
    where a float is meant), then `_resolve` (checks across fields, defaults derived from others).
    """

    # A class that sets this lists its fields after its subclasses' own (the TD settings after an agent's).
    listed_last: ClassVar[bool] = False

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name, field.metadata["check"](field.name, getattr(self, field.name)))
        self._resolve()

    def _resolve(self) -> None:
        """Checks across fields and derived defaults (set with ``object.__setattr__``: the dataclass is frozen
        for everyone else); none here."""

    @classmethod
    def names(cls) -> list[str]:
        """Field names: a class's own before those of bases marked ``listed_last``."""
        last = {
            field.name
            for base in cls.__mro__[1:]
            if dataclasses.is_dataclass(base) and vars(base).get("listed_last")
            for field in dataclasses.fields(base)
        }
        names = [field.name for field in dataclasses.fields(cls)]
        return [name for name in names if name not in last] + [name for name in names if name in last]

    @classmethod
    def help(cls, *, full: bool = False) -> dict[str, str]:
        """``{name: its one-sentence help}`` (``full=True``: the help, then the default and why)."""
        texts = {
            field.name: f"{field.metadata['help']} {field.metadata['why']}" if full else str(field.metadata["help"])
            for field in dataclasses.fields(cls)
        }
        return {name: texts[name] for name in cls.names()}

    @classmethod
    def defaults(cls) -> dict[str, JSONScalar]:
        """``{name: default}`` as declared (None where the value is derived from other fields)."""
        declared: dict[str, JSONScalar] = {
            field.name: field.default for field in dataclasses.fields(cls) if field.default is not dataclasses.MISSING
        }
        return {name: declared[name] for name in cls.names()}

    @classmethod
    def types(cls) -> dict[str, str]:
        """``{name: its annotation as written}``, e.g. ``"float | None"`` (for a command line's parsers)."""
        declared = {field.name: str(field.type) for field in dataclasses.fields(cls)}
        return {name: declared[name] for name in cls.names()}

    @classmethod
    def from_mapping(cls: type[S], values: Mapping[str, object]) -> S:
        """Settings from ``{name: value}`` (a command line, a config file, a checkpoint), checked."""
        unknown = sorted(set(values) - set(cls.names()))
        if unknown:
            raise LearnerConfigError(f"unknown hyperparameter(s) {', '.join(unknown)}; valid: {', '.join(cls.names())}")
        build: Callable[..., S] = cls  # the values are checked by __post_init__, whatever their type
        return build(**values)

    def as_dict(self) -> dict[str, JSONScalar]:
        """The resolved values (JSON-able), in the order of `names`: enough to rebuild these settings."""
        return {name: getattr(self, name) for name in self.names()}


def default_bonus_scale(reward_bound: float, gamma: float, fraction: int) -> float:
    """``reward_bound / (fraction * (1 - gamma))``, 1/fraction of the largest Q: the default ``k`` of the agents
    with a count bonus, or LearnerConfigError if it overflows."""
    default_k = reward_bound / (fraction * (1.0 - gamma))
    if not default_k < 1e300:  # the bonus must stay finite when added to Q
        raise LearnerConfigError(
            f"reward_bound / ({fraction} (1 - gamma)) overflows; use a smaller reward_bound or set k"
        )
    return default_k


class BonusScale:
    """Mixed into the settings of the agents with a count bonus (explore, approx, lspi): ``k`` None means
    ``reward_bound / (bonus_fraction * (1 - gamma))``, resolved when the settings are built."""

    k: float | None
    reward_bound: float
    gamma: float
    bonus_fraction: ClassVar[int] = 4

    def _resolve(self) -> None:
        if self.k is None:
            object.__setattr__(self, "k", default_bonus_scale(self.reward_bound, self.gamma, self.bonus_fraction))

    @property
    def bonus_scale(self) -> float:
        """k, resolved (None only before the settings are built)."""
        return 0.0 if self.k is None else self.k
