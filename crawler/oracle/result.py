"""The oracle's answer (`OracleResult`) and its disk cache, keyed by everything a solve depends on."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crawler import schema
from crawler.atomic import write_text_atomically
from crawler.envs import EnvConfig
from crawler.errors import CrawlerError

# Bump when a change here (or in the env's physics) changes what a solve returns: old cache files stop matching.
ORACLE_VERSION = 2
DEFAULT_GAMMAS = (0.8, 0.9, 0.95, 0.99)
MAX_CACHE_BYTES = 10 << 20  # a result is a few kilobytes


@dataclass
class OracleResult:
    """The best gait of one environment configuration, from its model and checked in the simulator.

    Speeds are metres per decision. `yardstick` is the best executed speed among the optimal cycle and its
    runners-up: the v* that regret and "fraction of optimal" are measured against. `discounted` is keyed by
    the discount written as a string ("0.8"), since JSON keys are strings. `markov` fractions are relative
    to the yardstick. `solve_seconds` is the time of the solve that made the result; a result read from the
    cache keeps it and has `from_cache` set.
    """

    yardstick: float
    optimal_model_speed: float  # Karp's maximum cycle mean on the model
    rvi_gain: float  # relative value iteration's gain on the same model
    rvi_iterations: int
    rvi_converged: bool
    cycle_states: list[int]
    cycle_buckets: list[list[int]]
    cycle_actions: list[int]
    cycle_moves: list[str]
    cycle_start: tuple[int, int]
    executed_speed: float  # of the optimal cycle
    runners_up: list[dict[str, Any]]
    discounted: dict[str, dict[str, Any]]
    markov: dict[str, int | float]
    walk_decisions: int
    seed: int
    env: dict[str, Any]
    solve_seconds: float
    oracle_version: int = ORACLE_VERSION
    cache_key: str = ""
    from_cache: bool = field(default=False, compare=False)  # set on load; not part of the stored result

    def to_json(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data.pop("from_cache")
        return data

    @classmethod
    def from_json(cls, data: Any, where: str = "oracle result") -> OracleResult:
        """From `to_json` output, every field type-checked (`crawler.schema`); else a `CrawlerError`."""
        return schema.load(cls, data, where)


def default_cache_dir() -> Path:
    """`$CRAWLER_CACHE_DIR` if set, else `~/.cache/crawler`."""
    configured = os.environ.get("CRAWLER_CACHE_DIR")
    return Path(configured) if configured else Path.home() / ".cache" / "crawler"


def _model_file_digest(xml_file: Path) -> str:
    """SHA-256 of the MJCF file and of the files it names (includes, meshes) that exist beside it."""
    digest = hashlib.sha256()
    text = xml_file.read_bytes()
    digest.update(text)
    for name in sorted(set(re.findall(rb'\bfile\s*=\s*"([^"]+)"', text))):
        referenced = xml_file.parent / name.decode(errors="replace")
        if referenced.is_file():
            digest.update(name)
            digest.update(referenced.read_bytes())
    return digest.hexdigest()


def oracle_cache_key(
    env_config: EnvConfig,
    walk_decisions: int,
    seed: int,
    gammas: tuple[float, ...] = DEFAULT_GAMMAS,
    runners_up: int = 5,
) -> str:
    """Hash of everything a solve depends on: the MJCF bytes, every EnvConfig field, the solve's arguments."""
    import mujoco

    env = env_config.make()  # also checks the settings and finds the model file
    try:
        identity = {
            "oracle_version": ORACLE_VERSION,
            "mjcf_sha256": _model_file_digest(Path(env.physics.xml_file)),
            "env_config": dataclasses.asdict(env_config),  # every CrawlerEnv argument, defaults included
            "mujoco": mujoco.__version__,
            "walk_decisions": walk_decisions,
            "seed": seed,
            "gammas": [float(g) for g in gammas],
            "runners_up": runners_up,
        }
    finally:
        env.close()
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()


def cache_file(key: str, cache_dir: Path | None = None) -> Path:
    """Where the result with `key` is cached (in `cache_dir`, default `default_cache_dir()`)."""
    return (cache_dir if cache_dir is not None else default_cache_dir()) / f"oracle-{key[:32]}.json"


def read_cache(path: Path, key: str) -> OracleResult | None:
    """The cached result at `path` if it is intact and has `key`, else None (solve again)."""
    try:
        if not path.is_file() or path.stat().st_size > MAX_CACHE_BYTES:
            return None
        result = OracleResult.from_json(json.loads(path.read_text()), str(path))
    except (OSError, ValueError, RecursionError, MemoryError):  # missing, unreadable or damaged: solve again
        return None
    if not (math.isfinite(result.yardstick) and abs(result.yardstick) <= 1.0):  # metres per decision
        return None
    if result.cache_key != key or result.oracle_version != ORACLE_VERSION:
        return None
    result.from_cache = True
    return result


def write_cache(path: Path, result: OracleResult) -> None:
    """Write atomically; a cache we cannot write is skipped, never fatal."""
    with contextlib.suppress(OSError, CrawlerError):
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomically(path, json.dumps(result.to_json(), indent=1))
