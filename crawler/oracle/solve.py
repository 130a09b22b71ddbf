"""`solve_oracle`: measure the model, solve it, execute the candidate gaits in the simulator, report the
yardstick (the best executed speed) with the discounted gaits and the Markov figures; cached on disk.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from crawler.envs import ACTION_NAMES, CrawlerEnv, EnvConfig
from crawler.envs.rollout import gait_speed, policy_rollout
from crawler.errors import CrawlerError
from crawler.oracle.model import DeterministicModel, WalkModel, walk_model
from crawler.oracle.result import (
    DEFAULT_GAMMAS,
    OracleResult,
    cache_file,
    oracle_cache_key,
    read_cache,
    write_cache,
)
from crawler.oracle.solvers import best_cycles, discounted_policy, follow_policy, relative_value_iteration

# An executed cycle is measured over at least this many cycles and this many decisions, after one warm-up cycle.
MEASURE_CYCLES = 5
MEASURE_DECISIONS = 60


def solve_oracle(
    env_config: EnvConfig,
    *,
    walk_decisions: int = 6000,
    seed: int = 0,
    gammas: tuple[float, ...] = DEFAULT_GAMMAS,
    runners_up: int = 5,
    use_cache: bool = True,
    cache_dir: Path | None = None,
    on_progress: Callable[[int, int], None] | None = None,
) -> OracleResult:
    """Measure the model, find the best gait and its runners-up, execute them; cached on disk by `oracle_cache_key`.

    Args:
        env_config: the environment to solve.
        walk_decisions: length of the random walk that measures the model.
        seed: the walk's random seed.
        gammas: discounts whose greedy policies are compared with the optimum.
        runners_up: how many next-best distinct cycles to execute besides the optimal one.
        use_cache: read and write the cache (`cache_dir`, default `default_cache_dir()`).
        on_progress: called with (decisions walked, walk length) as the model is measured.
    """
    if not isinstance(walk_decisions, int) or walk_decisions < 0:
        raise CrawlerError(f"walk_decisions must be a non-negative integer, got {walk_decisions!r}")
    gammas = tuple(float(g) for g in gammas)
    if not all(0.0 < g < 1.0 for g in gammas):
        raise CrawlerError(f"every discount must be in (0, 1), got {gammas}")
    if not isinstance(runners_up, int) or runners_up < 0:
        raise CrawlerError(f"runners_up must be a non-negative integer, got {runners_up!r}")
    key = oracle_cache_key(env_config, walk_decisions, seed, gammas, runners_up)
    path = cache_file(key, cache_dir)
    if use_cache:
        cached = read_cache(path, key)
        if cached is not None:
            return cached

    started = time.perf_counter()
    env = env_config.make()
    try:
        result = _solve(env, env_config, walk_decisions, seed, gammas, runners_up, key, on_progress)
    finally:
        env.close()
    result.solve_seconds = time.perf_counter() - started
    # Normalise through JSON so a fresh result and one read back from the cache compare equal.
    result = OracleResult.from_json(json.loads(json.dumps(result.to_json())))
    if use_cache:
        write_cache(path, result)
    return result


def _solve(
    env: CrawlerEnv,
    env_config: EnvConfig,
    walk_decisions: int,
    seed: int,
    gammas: tuple[float, ...],
    runners_up: int,
    key: str,
    on_progress: Callable[[int, int], None] | None,
) -> OracleResult:
    walk = walk_model(env, walk_decisions, seed, on_progress)
    model = DeterministicModel.from_walk(walk)
    weights, edge_action = model.edge_weights()

    cycles = [_cycle_record(env, mean, cycle, edge_action) for mean, cycle in best_cycles(weights, 1 + runners_up)]
    optimal = cycles[0]
    yardstick = max(c["executed_speed"] for c in cycles)
    rvi = relative_value_iteration(model)

    middle = env.state_index(env.arm_buckets // 2, env.hand_buckets // 2)
    discounted: dict[str, dict[str, Any]] = {}
    for gamma in gammas:
        policy = discounted_policy(model, gamma)
        transient, loop = follow_policy(model, policy, middle)
        loop_actions = [int(policy[s]) for s in loop]
        model_speed = float(np.mean([model.reward[s, policy[s]] for s in loop]))
        # Reach the loop, run it once to settle into its rhythm, then measure whole loops.
        executed = policy_rollout(env, policy, _measure_cycles(len(loop)) * len(loop), len(transient) + len(loop)).speed
        discounted[repr(gamma)] = {
            "model_speed": model_speed,
            "executed_speed": float(executed),
            "fraction_of_yardstick": float(executed / yardstick) if yardstick > 0 else float("nan"),
            "cycle_buckets": [list(env.buckets(s)) for s in loop],
            "cycle_moves": [ACTION_NAMES[a] for a in loop_actions],
        }

    markov = _markov_report(walk, optimal, yardstick)
    return OracleResult(
        yardstick=float(yardstick),
        optimal_model_speed=optimal["model_speed"],
        rvi_gain=rvi.gain,
        rvi_iterations=rvi.iterations,
        rvi_converged=rvi.converged,
        cycle_states=optimal["states"],
        cycle_buckets=optimal["buckets"],
        cycle_actions=optimal["actions"],
        cycle_moves=optimal["moves"],
        cycle_start=env.buckets(optimal["states"][0]),
        executed_speed=optimal["executed_speed"],
        runners_up=cycles[1:],
        discounted=discounted,
        markov=markov,
        walk_decisions=walk_decisions,
        seed=seed,
        env=dataclasses.asdict(env_config),
        solve_seconds=0.0,
        cache_key=key,
    )


def _markov_report(walk: WalkModel, optimal: dict[str, Any], yardstick: float) -> dict[str, float]:
    """How close the bucket state is to Markov: reward spread across visits of a pair, next-state purity."""
    legal = walk.legal == 1
    spread = walk.reward_spread()[legal]
    purity = walk.next_state_purity()[legal]
    cycle_pairs = (np.array(optimal["states"]), np.array(optimal["actions"]))
    scale = yardstick if yardstick > 0 else float("nan")  # a config that cannot crawl has no relative spread
    with warnings.catch_warnings():  # a walk too short for 3 visits per pair leaves NaN figures, not warnings
        warnings.simplefilter("ignore", RuntimeWarning)
        return {
            "spread_median_mm": float(np.nanmedian(spread) * 1000),
            "spread_p90_mm": float(np.nanpercentile(spread, 90) * 1000),
            "spread_median_fraction": float(np.nanmedian(spread) / scale),
            "spread_p90_fraction": float(np.nanpercentile(spread, 90) / scale),
            "cycle_spread_median_mm": float(np.nanmedian(walk.reward_spread()[cycle_pairs]) * 1000),
            "purity_min": float(np.nanmin(purity)),
            "purity_mean": float(np.nanmean(purity)),
            "legal_pairs": int(legal.sum()),
            "visits_min": int(walk.visits[legal].min()),
            "visits_mean": float(walk.visits[legal].mean()),
            "reset_fills": walk.reset_fills,
            "divergences": walk.divergences,
        }


# ----- executing in the simulator -----------------------------------------------------------------


def _measure_cycles(cycle_length: int) -> int:
    return max(MEASURE_CYCLES, math.ceil(MEASURE_DECISIONS / cycle_length))


def cycle_speed(env: CrawlerEnv, states: list[int], actions: list[int]) -> float:
    """Executed speed (m/decision) of a cycle: settled at its first state, one warm-up cycle, then measured."""
    return gait_speed(env, env.buckets(states[0]), actions, cycles=_measure_cycles(len(actions)), warmup_cycles=1)


def _cycle_record(env: CrawlerEnv, mean: float, closed_cycle: list[int], edge_action: np.ndarray) -> dict[str, Any]:
    states = _canonical_rotation(closed_cycle[:-1])
    actions = [int(edge_action[u, v]) for u, v in itertools.pairwise([*states, states[0]])]
    return {
        "states": states,
        "buckets": [list(env.buckets(s)) for s in states],
        "actions": actions,
        "moves": [ACTION_NAMES[a] for a in actions],
        "model_speed": float(mean),
        "executed_speed": cycle_speed(env, states, actions),
    }


def _canonical_rotation(states: list[int]) -> list[int]:
    # A cycle has no first state; start at its lowest index so equal cycles always read (and run) the same.
    first = states.index(min(states))
    return [int(s) for s in states[first:] + states[:first]]
