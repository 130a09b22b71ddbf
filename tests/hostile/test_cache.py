"""Damaged oracle-cache entries (issue 24): every part a reader uses is checked on read, and a damaged entry is
solved again with one warning line naming its file, never a KeyError or a failure on every later run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from crawler.envs import EnvConfig
from crawler.oracle import oracle_cache_key, solve_oracle
from crawler.oracle.result import cache_file, read_cache

CLASSIC = EnvConfig(robot="classic")  # solved in a second, so the test can damage a real entry


def _damage_methods(data: dict) -> None:
    del next(iter(data["methods"].values()))["best_steady_speed"]


def _damage_markov(data: dict) -> None:
    del data["markov"]["legal_pairs"]


def _damage_search(data: dict) -> None:
    data["search"]["walk_decisions"] = "many"


def _damage_fed(data: dict) -> None:
    data["fed"] = [{"source": "x"}]


def _damage_gait(data: dict) -> None:
    data["gait"] = {"start": [0, 0], "actions": [0, 0, 0]}  # not a gait at all


def _move_gait_off_the_grid(data: dict) -> None:
    data["gait"]["start"] = [100, 100]  # a gait, but not on this robot's grid


DAMAGES = {
    "method-without-best-steady-speed": _damage_methods,
    "markov-without-legal-pairs": _damage_markov,
    "search-cost-not-a-number": _damage_search,
    "fed-gait-without-steady-speed": _damage_fed,
    "bogus-gait": _damage_gait,
    "gait-off-the-grid": _move_gait_off_the_grid,
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_cache_entry_is_solved_again_with_a_warning(
    damage: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = oracle_cache_key(CLASSIC)
    solve_oracle(CLASSIC)  # fills the session's cache
    intact = json.loads(cache_file(key).read_text())
    assert read_cache(cache_file(key), key) is not None
    DAMAGES[damage](intact)
    damaged = tmp_path / cache_file(key).name
    damaged.write_text(json.dumps(intact))
    assert read_cache(damaged, key) is None
    warning = capsys.readouterr().err.strip().splitlines()
    assert len(warning) == 1 and str(damaged) in warning[0] and "solving it again" in warning[0]
