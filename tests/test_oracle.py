"""Tests of the optimal-gait oracle: Karp and the k-best cycle search on hand-made and random graphs, RVI
against Karp, the executed optimum against runners-up, the hand-written gait and the discounted gaits, and the
result cache (hits, keys, an unwritable folder).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from crawler.envs import ACTION_MOVES, EnvConfig, default_xml_file
from crawler.envs.gaits import handwritten_gait
from crawler.envs.rollout import gait_speed
from crawler.oracle import (
    DeterministicModel,
    OracleResult,
    best_cycles,
    default_cache_dir,
    max_mean_cycle,
    oracle_cache_key,
    relative_value_iteration,
    solve_oracle,
)

SMALL = EnvConfig(arm_buckets=5, hand_buckets=7)
SMALL_WALK = 2000  # ≈ 17 visits of each of the 116 legal pairs


def graph(n: int, edges: dict[tuple[int, int], float]) -> np.ndarray:
    weights = np.full((n, n), -np.inf)
    for (u, v), w in edges.items():
        weights[u, v] = w
    return weights


def cycle_mean(weights: np.ndarray, cycle: list[int]) -> float:
    return float(np.mean([weights[u, v] for u, v in itertools.pairwise(cycle)]))


def all_simple_cycles(weights: np.ndarray) -> list[tuple[float, frozenset[tuple[int, int]]]]:
    """Every simple cycle as (mean, edge set), by depth-first search from its lowest state (small graphs only)."""
    n = weights.shape[0]
    cycles = []

    def extend(path: list[int]) -> None:
        for v in np.flatnonzero(np.isfinite(weights[path[-1]])):
            v = int(v)
            if v == path[0]:
                closed = [*path, v]
                cycles.append((cycle_mean(weights, closed), frozenset(itertools.pairwise(closed))))
            elif v > path[0] and v not in path:
                extend([*path, v])

    for start in range(n):
        extend([start])
    return cycles


# ----- Karp and the k-best search ------------------------------------------------------------------


def test_karp_finds_best_cycle_away_from_state_zero() -> None:
    # 0 ⇄ 1 has mean 1; 2 → 3 → 4 → 2 has mean 3; a bridge joins them.
    weights = graph(5, {(0, 1): 1, (1, 0): 1, (1, 2): -5, (2, 3): 2, (3, 4): 3, (4, 2): 4, (4, 0): 0})
    mean, cycle = max_mean_cycle(weights)
    assert mean == pytest.approx(3.0)
    assert cycle[0] == cycle[-1] and sorted(cycle[:-1]) == [2, 3, 4]


def test_karp_self_loop_beats_longer_cycle() -> None:
    weights = graph(3, {(0, 1): 4, (1, 0): 4, (1, 2): 0, (2, 2): 5, (2, 0): 0})
    assert max_mean_cycle(weights) == (pytest.approx(5.0), [2, 2])


def test_karp_prefers_higher_mean_not_higher_total() -> None:
    # A long cycle with a large total (4 × 2.5 = 10) against a short one with a higher mean (3).
    weights = graph(6, {(0, 1): 2.5, (1, 2): 2.5, (2, 3): 2.5, (3, 0): 2.5, (3, 4): 0, (4, 5): 3, (5, 4): 3})
    mean, cycle = max_mean_cycle(weights)
    assert mean == pytest.approx(3.0) and sorted(cycle[:-1]) == [4, 5]


def test_karp_all_negative_and_acyclic() -> None:
    weights = graph(3, {(0, 1): -1, (1, 0): -3, (1, 2): -0.5, (2, 1): -0.5})
    assert max_mean_cycle(weights)[0] == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="no cycle"):
        max_mean_cycle(graph(3, {(0, 1): 1, (1, 2): 1}))


@pytest.mark.parametrize("seed", range(6))
def test_karp_and_k_best_match_brute_force_on_random_graphs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 6
    weights = np.where(rng.random((n, n)) < 0.45, rng.normal(size=(n, n)), -np.inf)
    cycles = sorted(all_simple_cycles(weights), key=lambda c: -c[0])
    if not cycles:
        pytest.skip("random graph without a cycle")
    mean, cycle = max_mean_cycle(weights)
    assert mean == pytest.approx(cycles[0][0])
    assert cycle_mean(weights, cycle) == pytest.approx(mean)
    found = best_cycles(weights, 5)
    assert [m for m, _ in found] == pytest.approx([m for m, _ in cycles[:5]])
    assert len({frozenset(itertools.pairwise(c)) for _, c in found}) == len(found)  # distinct


def test_rvi_gain_equals_karp_on_a_bucket_grid() -> None:
    # A random deterministic model on a 4 × 5 bucket grid (bipartite, so plain RVI would oscillate).
    arm_buckets, hand_buckets = 4, 5
    rng = np.random.default_rng(7)
    n = arm_buckets * hand_buckets
    reward = np.full((n, 4), -np.inf)
    next_state = np.tile(np.arange(n)[:, None], (1, 4))
    for state, action in itertools.product(range(n), range(4)):
        arm, hand = np.add(divmod(state, hand_buckets), ACTION_MOVES[action])
        if 0 <= arm < arm_buckets and 0 <= hand < hand_buckets:
            reward[state, action] = rng.normal()
            next_state[state, action] = arm * hand_buckets + hand
    model = DeterministicModel(reward, next_state)
    rvi = relative_value_iteration(model)
    assert rvi.converged
    assert rvi.gain == pytest.approx(max_mean_cycle(model.edge_weights()[0])[0], abs=1e-9)


# ----- the solve on a small discretisation -------------------------------------------------------


@pytest.fixture(scope="module")
def small_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("oracle-cache")


@pytest.fixture(scope="module")
def small_result(small_cache: Path) -> OracleResult:
    return solve_oracle(SMALL, walk_decisions=SMALL_WALK, seed=0, cache_dir=small_cache)


def check_result(result: OracleResult, config: EnvConfig, executed_fraction: float) -> None:
    assert result.rvi_converged
    assert result.rvi_gain == pytest.approx(result.optimal_model_speed, abs=1e-9)
    assert result.executed_speed > 0
    assert result.executed_speed >= executed_fraction * result.optimal_model_speed
    assert len(result.runners_up) == 5
    model_speeds = [result.optimal_model_speed] + [r["model_speed"] for r in result.runners_up]
    assert model_speeds == sorted(model_speeds, reverse=True)
    for runner in result.runners_up:
        assert result.yardstick >= runner["executed_speed"]
    assert result.yardstick >= result.executed_speed
    env = config.make()
    handwritten = gait_speed(env, *handwritten_gait(env))
    # The cycle closes in the buckets: the moves bring the start state back.
    position = np.array(result.cycle_start)
    for action in result.cycle_actions:
        position = position + ACTION_MOVES[action]
    assert tuple(position) == result.cycle_start
    env.close()
    assert result.yardstick >= handwritten - 1e-4  # 0.1 mm/decision of measuring noise
    assert result.discounted["0.99"]["executed_speed"] >= result.discounted["0.8"]["executed_speed"]
    assert result.markov["purity_min"] == 1.0


def test_small_oracle_beats_runners_up_and_handwritten_gait(small_result: OracleResult) -> None:
    # Measured (5 × 7, walk 2000, seed 0): Karp 13.857 mm/decision = RVI gain; a 4-move cycle executing at
    # 13.572 (97.9 %); runners-up 13.70 … 13.50 model, 13.02 … 12.86 executed; γ 0.8 / 0.99: 8.07 / 13.57.
    check_result(small_result, SMALL, executed_fraction=0.9)


def test_default_oracle_from_cache() -> None:
    # The default 9 × 13 solve takes ≈ 6 s the first time, then comes from the user's cache.
    # Measured (walk 6000, seed 0): Karp 9.843 mm/decision = RVI gain; a 14-move cycle from (5, 1) (the
    # hand-written gait's) executing at 9.559 (97.1 %) = the yardstick; runners-up 9.52 … 9.13 model,
    # 9.38 … 8.94 executed; γ 0.8 / 0.9 / 0.95 / 0.99 executed 4.68 / 8.99 / 9.10 / 9.56 (49 … 100 %).
    result = solve_oracle(EnvConfig())
    check_result(result, EnvConfig(), executed_fraction=0.9)
    assert result.discounted["0.8"]["fraction_of_yardstick"] < 0.7  # a too-small γ caps the gait


def test_result_round_trips_through_json(small_result: OracleResult) -> None:
    data = json.loads(json.dumps(small_result.to_json()))
    assert OracleResult.from_json(data) == small_result


# ----- the cache ---------------------------------------------------------------------------------


def test_second_call_is_a_fast_identical_hit(small_result: OracleResult, small_cache: Path) -> None:
    started = time.perf_counter()
    again = solve_oracle(SMALL, walk_decisions=SMALL_WALK, seed=0, cache_dir=small_cache)
    assert time.perf_counter() - started < 1.0
    assert again.from_cache
    assert again == small_result
    assert len(list(small_cache.glob("oracle-*.json"))) == 1
    assert not list(small_cache.glob(".*tmp"))


def test_every_config_field_and_the_model_bytes_change_the_key(tmp_path: Path) -> None:
    base = EnvConfig()
    keys = {oracle_cache_key(base, 6000, 0)}
    changed: dict[str, object] = {
        "arm_buckets": 7,
        "hand_buckets": 11,
        "arm_range": (-25.0, 25.0),
        "hand_range": (-140.0, 0.0),
        "control_period": 0.35,
        "settle_limit": 0.9,
        "rest_speed": 0.03,
        "friction_scale": 0.9,
        "mass_scale": 1.1,
    }
    copy = tmp_path / "crawler.xml"
    shutil.copy(default_xml_file(), copy)
    changed["xml_file"] = str(copy)
    assert set(changed) == {f.name for f in dataclasses.fields(EnvConfig)}, "a new EnvConfig field: test it"
    for name, value in changed.items():
        keys.add(oracle_cache_key(dataclasses.replace(base, **{name: value}), 6000, 0))
    keys.add(oracle_cache_key(base, 5000, 0))
    keys.add(oracle_cache_key(base, 6000, 1))
    assert len(keys) == 1 + len(changed) + 2
    same_path = dataclasses.replace(base, xml_file=str(copy))
    before = oracle_cache_key(same_path, 6000, 0)
    copy.write_bytes(copy.read_bytes() + b"\n<!-- edited -->\n")
    assert oracle_cache_key(same_path, 6000, 0) != before
    assert oracle_cache_key(same_path, 6000, 0) == oracle_cache_key(same_path, 6000, 0)


def test_unwritable_cache_dir_still_solves(tmp_path: Path) -> None:
    # A folder below a plain file can never be created (even as root, unlike a chmod'ed folder).
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    result = solve_oracle(SMALL, walk_decisions=300, gammas=(0.9,), runners_up=0, cache_dir=blocker / "cache")
    assert not result.from_cache and result.yardstick > 0
    assert result.markov["reset_fills"] >= 0 and result.markov["visits_min"] >= 1


def test_cache_dir_comes_from_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("CRAWLER_CACHE_DIR", str(tmp_path))
    assert default_cache_dir() == tmp_path
    monkeypatch.delenv("CRAWLER_CACHE_DIR")
    assert default_cache_dir() == Path.home() / ".cache" / "crawler"
