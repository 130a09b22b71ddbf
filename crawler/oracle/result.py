"""The oracle's answer (`OracleResult`) and its disk cache, keyed by everything a solve depends on."""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco

from crawler import schema
from crawler.atomic import write_text_atomically
from crawler.envs import EnvConfig
from crawler.envs.gaits import MAX_YARDSTICK, Gait
from crawler.envs.model_files import model_file_digest
from crawler.errors import CrawlerError

# Bump when a change here (or in the env's physics) changes what a solve returns: old cache files stop matching.
ORACLE_VERSION = 5
DEFAULT_GAMMAS = (0.8, 0.9, 0.95, 0.99)
MAX_CACHE_BYTES = 10 << 20  # a result is a few tens of kilobytes
# How far a cached yardstick may sit from what its certificate implies (rounding only; JSON keeps 17 digits).
YARDSTICK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class OracleMethod:
    """How the oracle solves an environment; every field is part of the cache key.

    Attributes:
        walk_decisions: length of the random walk that measures the model; None scales it with the grid
            (`default_walk_decisions`).
        seed: seed of the walk and of the local search's neighbour order.
        gammas: discounts whose greedy policies propose gaits and fill the γ table.
        runners_up: how many next-best cycles of the averaged model to execute besides its best one.
        history_cycles: how many best cycles of the history model (previous move in the state) to execute,
            besides the loops of its discounted greedy policies; 0 turns the history model off.
        refit_rounds: at most this many rounds of the in-gait model (re-priced by executed gaits, solved again).
        search_evaluations: gaits the local search may screen in all.
        finalists: how many of the best screened candidates are measured over the steady window.
    """

    walk_decisions: int | None = None
    seed: int = 0
    gammas: tuple[float, ...] = DEFAULT_GAMMAS
    runners_up: int = 5
    history_cycles: int = 4
    refit_rounds: int = 10
    search_evaluations: int = 150
    finalists: int = 6

    def check(self) -> None:
        """A `CrawlerError` naming the first field out of range."""
        counts = {
            "seed": 0,
            "runners_up": 0,
            "history_cycles": 0,
            "refit_rounds": 0,
            "search_evaluations": 0,
            "finalists": 1,
        }
        if self.walk_decisions is not None:
            counts["walk_decisions"] = 0
        for name, smallest in counts.items():
            value = getattr(self, name)
            if type(value) is not int or not smallest <= value <= 10_000_000:
                raise CrawlerError(f"{name} must be an integer in [{smallest}, 10000000], got {value!r}")
        if not self.gammas or not all(isinstance(g, float) and 0.0 < g < 1.0 for g in self.gammas):
            raise CrawlerError(f"every discount must be a number in (0, 1), got {self.gammas!r}")

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class OracleResult:
    """The best gait of one environment configuration, found by executing candidates in the simulator.

    Speeds are metres per decision. `yardstick` is the steady-window speed (`crawler.envs.gaits`) of `gait`,
    the fastest gait any method found: the v* that regret and "fraction of optimal" are measured against.
    `found_by` names the method that proposed it. The certificate: `methods` (per method, the candidates
    it proposed and its best screened and steady speeds), the averaged model's best cycle with its model
    speed and executed speed (`optimal_model_speed`, `model_cycle_executed`), `markov` (reward spread
    across visits of a pair, relative to the yardstick), and `search` (walk length, seconds, decisions
    executed). `discounted` is keyed by the discount written as a string ("0.8"), since JSON keys are
    strings. `fed` lists gaits given from outside with their steady speeds. A result read from the cache
    keeps its `solve_seconds` and has `from_cache` set.
    """

    yardstick: float
    gait: dict[str, Any]
    found_by: str
    optimal_model_speed: float  # Karp's maximum cycle mean on the averaged model
    model_cycle_executed: float  # that cycle, executed over the steady window
    rvi_gain: float  # relative value iteration's gain on the same model
    rvi_iterations: int
    rvi_converged: bool
    model_cycles: list[dict[str, Any]]
    methods: dict[str, dict[str, Any]]
    discounted: dict[str, dict[str, Any]]
    markov: dict[str, int | float]
    search: dict[str, int | float]
    fed: list[dict[str, Any]]
    method: dict[str, Any]
    env_config: dict[str, Any] = field(metadata={"key": "env"})  # the EnvConfig solved, as JSON
    solve_seconds: float
    oracle_version: int = ORACLE_VERSION
    cache_key: str = ""
    from_cache: bool = field(default=False, compare=False)  # set on load; not part of the stored result

    def to_json(self) -> dict[str, Any]:
        data = schema.dump(self)
        data.pop("from_cache")
        return data

    @classmethod
    def from_json(cls, data: object, where: str = "oracle result") -> OracleResult:
        """From `to_json` output, every field type-checked (`crawler.schema`); else a `CrawlerError`."""
        return schema.load(cls, data, where)

    @property
    def best_gait(self) -> Gait:
        return Gait.from_json(self.gait, "the oracle's gait")

    def check_certificate(self, where: str) -> None:
        """Every part a reader uses is there and of its type: the gait fits its grid, and each row of the
        certificate has its numbers. Else a `CrawlerError` naming the part (a damaged cache entry)."""
        gait = self.best_gait
        arm, hand = self.env_config.get("arm_buckets"), self.env_config.get("hand_buckets")
        if not (isinstance(arm, int) and isinstance(hand, int) and gait.fits(arm, hand)):
            raise CrawlerError(f"{where}: its gait does not fit its {arm} x {hand} grid")
        for label, row in self.methods.items():
            _numbers(row, ("candidates", "best_screen_speed"), f"{where}: method {label}")
            _numbers(row, ("best_steady_speed",), f"{where}: method {label}", optional=True)
        for row in self.fed:
            _numbers(row, ("steady_speed",), f"{where}: a fed gait")
        for gamma, row in self.discounted.items():
            _numbers(row, ("model_speed", "executed_speed", "fraction_of_yardstick"), f"{where}: γ = {gamma}")
        markov_keys = ("legal_pairs",) if self.env_config.get("robot") == "classic" else MARKOV_KEYS
        _numbers(self.markov, markov_keys, f"{where}: its Markov check")
        _numbers(self.search, SEARCH_KEYS, f"{where}: its search cost")
        self._check_yardstick(where)

    def _check_yardstick(self, where: str) -> None:
        """The yardstick is what its certificate implies: the fastest steady speed measured (at least every
        method's, fed gait's and discount's), and each discount's executed speed over its fraction of it."""
        measured = [row.get("best_steady_speed") for row in self.methods.values()]
        measured += [row["steady_speed"] for row in self.fed]
        measured += [row["executed_speed"] for row in self.discounted.values()]
        fastest = max((speed for speed in measured if isinstance(speed, (int, float))), default=None)
        if fastest is not None and self.yardstick < fastest - YARDSTICK_TOLERANCE * abs(fastest):
            raise CrawlerError(f"{where}: its yardstick {self.yardstick:g} is below a gait it measured ({fastest:g})")
        for gamma, row in self.discounted.items():
            fraction = row["fraction_of_yardstick"]
            implied = row["executed_speed"] / fraction if fraction else self.yardstick
            if abs(implied - self.yardstick) > YARDSTICK_TOLERANCE * abs(implied):
                raise CrawlerError(
                    f"{where}: its yardstick {self.yardstick:g} is not what γ = {gamma}'s row implies ({implied:g})"
                )


# What `crawler optimal` and the studies read from a result's certificate, checked on every cache read.
MARKOV_KEYS = (
    "spread_median_mm",
    "spread_median_fraction",
    "spread_p90_mm",
    "spread_p90_fraction",
    "gait_spread_median_mm",
    "purity_min",
    "purity_mean",
    "legal_pairs",
    "visits_min",
)
SEARCH_KEYS = (
    "walk_decisions",
    "walk_seconds",
    "decisions_executed",
    "screenings",
    "search_seconds",
    "periodic_screenings",
    "steady_measurements",
)


def _numbers(row: object, keys: tuple[str, ...], where: str, optional: bool = False) -> None:
    """Each of `keys` in the mapping `row` is a finite number (or None where `optional`), else a `CrawlerError`."""
    if not isinstance(row, dict):
        raise CrawlerError(f"{where} is not a table")
    for key in keys:
        value = row.get(key)
        if value is None and optional and key in row:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise CrawlerError(f"{where} has no number {key!r}")


def default_cache_dir() -> Path:
    """`$CRAWLER_CACHE_DIR` if set, else `~/.cache/crawler`."""
    configured = os.environ.get("CRAWLER_CACHE_DIR")
    return Path(configured) if configured else Path.home() / ".cache" / "crawler"


def oracle_cache_key(env_config: EnvConfig, method: OracleMethod | None = None) -> str:
    """Hash of everything a solve depends on: the MJCF bytes, every EnvConfig field, every method field."""
    env = env_config.make()  # also checks the settings and finds the model file
    try:
        model_file = env.model_file()
        identity = {
            "oracle_version": ORACLE_VERSION,
            # The classic robot is geometry in code, which ORACLE_VERSION covers.
            "mjcf_sha256": None if model_file is None else model_file_digest(model_file),
            "env_config": env_config.identity(),  # every field, defaults included
            "mujoco": mujoco.__version__,
            "method": (method or OracleMethod()).to_json(),
        }
    finally:
        env.close()
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()


def cache_file(key: str, cache_dir: Path | None = None) -> Path:
    """Where the result with `key` is cached (in `cache_dir`, default `default_cache_dir()`)."""
    return (cache_dir if cache_dir is not None else default_cache_dir()) / f"oracle-{key[:32]}.json"


def read_cache(path: Path, key: str, warn: bool = True) -> OracleResult | None:
    """The cached result at `path` if it is intact and has `key`, else None (solve again); a damaged entry is one
    warning line naming the file (unless `warn` is False: a second read of the same file)."""
    try:
        if not path.is_file() or path.stat().st_size > MAX_CACHE_BYTES:
            return None
        result = OracleResult.from_json(json.loads(path.read_text()), str(path))
        result.check_certificate(str(path))
    except CrawlerError as damage:  # readable, but a part is missing or wrong: say so, and solve again
        if warn:
            what = str(damage).removeprefix(f"{path}: ")
            sys.stderr.write(f"crawler: warning: the cached yardstick {path} is damaged ({what}); solving it again\n")
        return None
    except (OSError, ValueError, RecursionError, MemoryError):  # missing or unreadable: solve again
        return None
    bound = MAX_YARDSTICK.get(str(result.env_config.get("robot", "physics")), 0.0)
    if not (math.isfinite(result.yardstick) and abs(result.yardstick) <= bound):
        return None
    if result.cache_key != key or result.oracle_version != ORACLE_VERSION:
        return None
    result.from_cache = True
    return result


def cached_yardstick(env_config: EnvConfig) -> tuple[float, Path] | None:
    """The yardstick the cache holds for `env_config` (the default method) and its file, never solving; None
    where there is no intact entry."""
    key = oracle_cache_key(env_config)
    path = cache_file(key)
    result = read_cache(path, key, warn=False)
    return None if result is None else (result.yardstick, path)


def write_cache(path: Path, result: OracleResult) -> None:
    """Write atomically; a cache we cannot write is skipped, never fatal."""
    with contextlib.suppress(OSError, CrawlerError):
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomically(path, json.dumps(result.to_json(), indent=1))


@contextlib.contextmanager
def cache_lock(path: Path) -> Iterator[None]:
    """Hold the cache entry at `path` for this process: an exclusive `flock` on a lock file beside it, so that two
    processes (xdist workers, two studies) that miss the same key solve it once, the second waiting for the first.
    The kernel releases the lock when the holder exits, even killed; a folder we cannot write is not locked."""
    descriptor = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        descriptor = os.open(path.with_suffix(".lock"), os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        fcntl.flock(descriptor, fcntl.LOCK_EX)
    except OSError:  # an unwritable folder, or a file system without flock: solve unlocked
        if descriptor is not None:
            os.close(descriptor)
        descriptor = None
    except BaseException:  # a stop while waiting for the lock
        if descriptor is not None:
            os.close(descriptor)
        raise
    try:
        yield
    finally:
        if descriptor is not None:
            os.close(descriptor)  # releases the lock
