"""The schema of a gait search's state file (`gait_search.json`): its rows as dataclasses for `crawler.schema`, and
the range checks that types cannot say (counts, lengths, indices, a result that agrees with its restarts), run
on every resume and replay."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crawler import schema
from crawler.envs.periodic_gait import PeriodicGait
from crawler.errors import CrawlerError

CERTIFICATE_WINDOWS = 5  # the windows a result's gaits are certified over
# A search coordinate beyond this is damage: the box is [0, 1], and a phase moves by about a turn per sigma.
MAX_COORDINATE = 1e6
# Two speeds or gaits a resume computes from the same floats agree to rounding only.
AGREEMENT = 1e-9


@dataclass(frozen=True)
class RestartRow:
    """One finished restart: its CMA-ES budget spent, its best score (m/s) and point, and that point's gait."""

    restart: int
    evaluations: int
    simulated_seconds: float
    best_score: float
    best_x: list[float]
    gait: dict[str, Any]  # a `PeriodicGait.to_json`


@dataclass(frozen=True)
class CertifiedRow:
    """A restart's best gait run over `CERTIFICATE_WINDOWS` windows: its speed, the windows' speeds and spread."""

    restart: int
    speed: float
    window_speeds: list[float]
    spread: float
    period_seconds: float
    window_seconds: float
    simulated_seconds: float


@dataclass(frozen=True)
class SearchResult:
    """The certificate: the chosen restart's row, whether it is steady, its gait, every restart's row, the cost."""

    best_restart: int
    speed: float
    window_speeds: list[float]
    spread: float
    period_seconds: float
    window_seconds: float
    simulated_seconds: float  # the whole search's, restarts and certificate
    steady: bool
    gait: dict[str, Any]
    restarts: list[CertifiedRow]
    evaluations: int


@dataclass(frozen=True)
class SearchState:
    """The whole file; `settings` are checked by `GaitSearchSettings.check`, `result` is there once it ended."""

    format: str
    settings: dict[str, Any]
    restarts: list[RestartRow]
    result: SearchResult | None = None


@dataclass(frozen=True)
class SearchShape:
    """What the settings imply of a state: its restarts, the most evaluations one may spend (the budget, or one
    generation where that is larger), the length of a point, and the gait a point stands for."""

    restarts: int
    most_evaluations: int
    point_size: int
    gait_of: Callable[[np.ndarray], PeriodicGait]


def check_state(state: object, where: str, shape: SearchShape) -> SearchState:
    """The state `state` typed and range-checked against `shape`, or a `CrawlerError` naming the field."""
    typed = schema.load(SearchState, state, where)
    rows = typed.restarts
    if len(rows) > shape.restarts:
        raise CrawlerError(f"{where}: {len(rows)} restarts of {shape.restarts}")
    for index, row in enumerate(rows):
        _check_restart(row, index, f"{where}: restart {index}", shape)
    if typed.result is not None:
        _check_result(typed.result, rows, f"{where}: result", shape)
    return typed


def _check_restart(row: RestartRow, index: int, where: str, shape: SearchShape) -> None:
    if row.restart != index:
        raise CrawlerError(f"{where} is numbered {row.restart}")
    if not 1 <= row.evaluations <= shape.most_evaluations:
        raise CrawlerError(f"{where}: evaluations {row.evaluations} not in [1, {shape.most_evaluations}]")
    _finite(where, simulated_seconds=row.simulated_seconds, best_score=row.best_score)
    if row.simulated_seconds < 0:
        raise CrawlerError(f"{where}: simulated_seconds {row.simulated_seconds:g} is negative")
    point = np.asarray(row.best_x, dtype=np.float64)
    if point.shape != (shape.point_size,) or not (np.abs(point) <= MAX_COORDINATE).all():  # NaN fails too
        raise CrawlerError(f"{where}: best_x must be {shape.point_size} finite numbers of at most {MAX_COORDINATE:g}")
    gait = PeriodicGait.from_json(row.gait, f"{where} gait")
    if not _same(gait.to_json(), shape.gait_of(point).to_json()):
        raise CrawlerError(f"{where}: its gait is not the one its best_x stands for")


def _check_result(result: SearchResult, rows: Sequence[RestartRow], where: str, shape: SearchShape) -> None:
    if len(rows) != shape.restarts or len(result.restarts) != len(rows):
        raise CrawlerError(f"{where} certifies {len(result.restarts)} of {len(rows)} restarts ({shape.restarts} asked)")
    for index, row in enumerate(result.restarts):
        label = f"{where} restart {index}"
        if row.restart != index:
            raise CrawlerError(f"{label} is numbered {row.restart}")
        _finite(label, speed=row.speed, spread=row.spread, simulated_seconds=row.simulated_seconds)
        if len(row.window_speeds) != CERTIFICATE_WINDOWS or not all(map(math.isfinite, row.window_speeds)):
            raise CrawlerError(f"{label}: window_speeds must be {CERTIFICATE_WINDOWS} finite numbers")
        if not (row.spread >= 0 and row.period_seconds > 0 and row.window_seconds > 0):
            raise CrawlerError(f"{label}: a negative spread, or a period or window that is not positive")
    if not 0 <= result.best_restart < len(rows):
        raise CrawlerError(f"{where}: best_restart {result.best_restart} is no restart (0-{len(rows) - 1})")
    best = result.restarts[result.best_restart]
    chosen = {name: getattr(best, name) for name in ("speed", "window_speeds", "spread", "period_seconds")}
    if not _same(chosen, {name: getattr(result, name) for name in chosen}):
        raise CrawlerError(f"{where}: its speed and windows are not restart {result.best_restart}'s")
    if not _same(result.gait, rows[result.best_restart].gait):
        raise CrawlerError(f"{where}: its gait is not restart {result.best_restart}'s")
    if result.evaluations != sum(row.evaluations for row in rows):
        raise CrawlerError(f"{where}: evaluations {result.evaluations} is not the restarts' sum")
    _finite(where, simulated_seconds=result.simulated_seconds)


def _finite(where: str, **numbers: float) -> None:
    for name, value in numbers.items():
        schema.finite(value, where, name)


def _same(a: object, b: object) -> bool:
    """Two JSON values equal, numbers to `AGREEMENT` (relative)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[key], b[key]) for key in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=AGREEMENT, abs_tol=AGREEMENT)
    return a == b
