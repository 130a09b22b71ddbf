"""The optimal-gait oracle: the discretised crawler's model measured from continuous motion, and its best cycle.

`walk_model` gathers per-(state, action) statistics on one long walk; Karp's `max_mean_cycle`, relative value
iteration and discounted value iteration solve that model; `solve_oracle` executes their gaits in the simulator
and caches the `OracleResult`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import heapq
import itertools
import json
import math
import os
import re
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from crawler.atomic import write_text_atomically
from crawler.env import ACTION_NAMES, CrawlerEnv
from crawler.errors import CrawlerError
from crawler.gaits import gait_speed

if TYPE_CHECKING:  # experiment may come to import the oracle; keep the runtime import one-way
    from crawler.experiment import EnvConfig

# Bump when a change here (or in the env's physics) changes what a solve returns: old cache files stop matching.
ORACLE_VERSION = 1
DEFAULT_GAMMAS = (0.8, 0.9, 0.95, 0.99)
# An executed cycle is measured over at least this many cycles and this many decisions, after one warm-up cycle.
MEASURE_CYCLES = 5
MEASURE_DECISIONS = 60


# ----- the model ---------------------------------------------------------------------------------


@dataclass
class WalkModel:
    """Statistics of (state, action) pairs gathered along one continuous walk.

    Attributes:
        visits: (S, A) number of times each pair was taken.
        reward_sum, reward_sq_sum: (S, A) sums of reward and squared reward (metres, metres²).
        next_counts: (S, A, S) how often each pair led to each next state.
        legal: (S, A) int8 action masks of the environment.
        reset_fills: pairs the walk missed that were then tried once from a settled reset.
        divergences: decisions dropped from the statistics because the physics diverged.
    """

    visits: np.ndarray
    reward_sum: np.ndarray
    reward_sq_sum: np.ndarray
    next_counts: np.ndarray
    legal: np.ndarray
    reset_fills: int = 0
    divergences: int = 0

    @classmethod
    def empty(cls, n_states: int, n_actions: int, legal: np.ndarray) -> WalkModel:
        return cls(
            visits=np.zeros((n_states, n_actions), dtype=np.int64),
            reward_sum=np.zeros((n_states, n_actions)),
            reward_sq_sum=np.zeros((n_states, n_actions)),
            next_counts=np.zeros((n_states, n_actions, n_states), dtype=np.int64),
            legal=legal.copy(),
        )

    def add(self, state: int, action: int, reward: float, next_state: int) -> None:
        self.visits[state, action] += 1
        self.reward_sum[state, action] += reward
        self.reward_sq_sum[state, action] += reward * reward
        self.next_counts[state, action, next_state] += 1

    def mean_reward(self) -> np.ndarray:
        """(S, A) mean reward per pair; NaN where never visited."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.visits > 0, self.reward_sum / self.visits, np.nan)

    def reward_spread(self, min_visits: int = 3) -> np.ndarray:
        """(S, A) standard deviation of a pair's reward across its visits; NaN below `min_visits`."""
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = self.reward_sum / self.visits
            var = np.maximum(self.reward_sq_sum / self.visits - mean**2, 0.0)
        return np.where(self.visits >= min_visits, np.sqrt(var), np.nan)

    def next_state_purity(self, min_visits: int = 3) -> np.ndarray:
        """(S, A) fraction of visits that went to the pair's most common next state; NaN below `min_visits`."""
        with np.errstate(invalid="ignore", divide="ignore"):
            purity = self.next_counts.max(axis=2) / self.visits
        return np.where(self.visits >= min_visits, purity, np.nan)

    def most_likely_next(self) -> np.ndarray:
        """(S, A) most common next state of each pair (-1 where never visited)."""
        return np.where(self.visits > 0, self.next_counts.argmax(axis=2), -1)


def walk_model(env: CrawlerEnv, decisions: int, seed: int) -> WalkModel:
    """Random walk over legal actions for `decisions` steps from the middle state, as one continuous motion.

    Pairs the walk has not tried by the end are then tried from a settled reset into their state, so the
    model covers every legal pair.
    """
    rng = np.random.default_rng(seed)
    model = WalkModel.empty(env.n_states, 4, env.action_masks)
    state, info = env.reset(seed=seed)
    for _ in range(decisions):
        action = int(rng.choice(np.flatnonzero(info["action_mask"])))
        next_state, reward, _, _, info = env.step(action)
        if info["diverged"]:
            model.divergences += 1
        else:
            model.add(state, action, reward, next_state)
        state = next_state
    for state, action in np.argwhere((model.visits == 0) & (env.action_masks == 1)):
        arm_bucket, hand_bucket = env.buckets(state)
        env.reset(options={"arm_bucket": int(arm_bucket), "hand_bucket": int(hand_bucket)})
        next_state, reward, _, _, info = env.step(int(action))
        model.reset_fills += 1
        if info["diverged"]:
            model.divergences += 1
        else:
            model.add(int(state), int(action), reward, next_state)
    return model


@dataclass(frozen=True)
class DeterministicModel:
    """The walk model reduced to one outcome per legal pair: mean reward and most likely next state.

    Attributes:
        reward: (S, A) mean reward in metres; -inf for illegal or never-seen pairs (so no planner picks them).
        next_state: (S, A) most likely next state; the state itself for illegal pairs.
    """

    reward: np.ndarray
    next_state: np.ndarray

    @classmethod
    def from_walk(cls, model: WalkModel) -> DeterministicModel:
        known = (model.legal == 1) & (model.visits > 0)
        reward = np.where(known, model.mean_reward(), -np.inf)
        self_loops = np.broadcast_to(np.arange(model.legal.shape[0])[:, None], model.legal.shape)
        next_state = np.where(known, model.most_likely_next(), self_loops)
        return cls(reward=reward, next_state=next_state)

    @property
    def n_states(self) -> int:
        return self.reward.shape[0]

    def edge_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(S, S) graph weights (mean reward of u → v, -inf if no legal action leads there) and the action used."""
        weights = np.full((self.n_states, self.n_states), -np.inf)
        edge_action = np.full((self.n_states, self.n_states), -1, dtype=np.int64)
        for state, action in np.argwhere(np.isfinite(self.reward)):
            target = self.next_state[state, action]
            # Two actions into one state cannot happen with bucket moves; if it ever does, the better one counts.
            if self.reward[state, action] > weights[state, target]:
                weights[state, target] = self.reward[state, action]
                edge_action[state, target] = action
        return weights, edge_action


# ----- solvers -----------------------------------------------------------------------------------


def max_mean_cycle(weights: np.ndarray) -> tuple[float, list[int]]:
    """Karp's algorithm on a dense graph: the cycle of maximum mean edge weight and its states.

    `weights[u, v]` is the weight of edge u → v, -inf where there is none. Returns (mean, [s0, s1, ..., s0]).
    Raises ValueError if the graph has no cycle.
    """
    n = weights.shape[0]
    states = np.arange(n)
    # Predecessor lists padded to the largest in-degree (4 for bucket moves): each round costs O(n · degree).
    has_edge = np.isfinite(weights)
    degree = max(1, int(has_edge.sum(axis=0).max()))
    predecessors = np.argsort(~has_edge, axis=0, kind="stable")[:degree].T  # (n, degree), real edges first
    predecessor_weights = weights[predecessors, states[:, None]]  # -inf in the padding
    best_to = np.full((n + 1, n), -np.inf)  # best_to[k, v]: heaviest walk of exactly k edges ending in v
    best_to[0] = 0.0  # walks may start anywhere (a virtual source joined to every state)
    parent = np.zeros((n + 1, n), dtype=np.int64)
    for k in range(1, n + 1):
        candidates = best_to[k - 1][predecessors] + predecessor_weights
        choice = candidates.argmax(axis=1)
        parent[k] = predecessors[states, choice]
        best_to[k] = candidates[states, choice]
    reachable = np.isfinite(best_to[n])
    if not reachable.any():
        raise ValueError("the graph has no cycle")
    with np.errstate(invalid="ignore"):
        ratios = (best_to[n][None, :] - best_to[:n]) / (n - np.arange(n))[:, None]
    ratios[~np.isfinite(ratios)] = np.inf  # no k-edge walk into v: that k puts no bound on v
    value_of = np.where(reachable, ratios.min(axis=0), -np.inf)
    end = int(np.argmax(value_of))
    # The heaviest n-edge walk into the best `end` is made of maximum-mean cycles plus a path; in exact
    # arithmetic every cycle on it is optimal, so take the best of them (robust to rounding).
    walk = [end]
    for k in range(n, 0, -1):
        walk.append(int(parent[k, walk[-1]]))
    walk.reverse()
    best_mean, best_cycle = -math.inf, [end, end]
    open_positions: dict[int, int] = {}
    stack: list[int] = []
    for state in walk:
        if state in open_positions:
            start = open_positions[state]
            cycle = [*stack[start:], state]
            mean = float(np.mean([weights[u, v] for u, v in itertools.pairwise(cycle)]))
            if mean > best_mean:
                best_mean, best_cycle = mean, cycle
            for dropped in stack[start + 1 :]:
                del open_positions[dropped]
            del stack[start + 1 :]
        else:
            open_positions[state] = len(stack)
            stack.append(state)
    return best_mean, best_cycle


def best_cycles(weights: np.ndarray, count: int, max_expansions: int = 400) -> list[tuple[float, list[int]]]:
    """The `count` distinct simple cycles of highest mean, best first, each as (mean, [s0, ..., s0]).

    Best-first search over subgraphs: a node is the graph with a set of edges removed, valued by its Karp
    cycle. Every cycle of a node's graph other than the node's own cycle misses one of that cycle's edges,
    so the children (one per edge, removed) cover all of them; children never beat their parent, so cycles
    leave the queue in order of mean. Subgraphs overlap, so a cycle can come out again: it is skipped, but
    its node is still expanded to keep the cover complete. `max_expansions` bounds the work.
    """
    found: list[tuple[float, list[int]]] = []
    seen_cycles: set[frozenset[tuple[int, int]]] = set()
    seen_removals: set[frozenset[tuple[int, int]]] = set()
    tie_breaker = itertools.count()
    queue: list[tuple[float, int, frozenset[tuple[int, int]], list[int]]] = []

    def push(removed: frozenset[tuple[int, int]]) -> None:
        if removed in seen_removals:
            return
        seen_removals.add(removed)
        subgraph = weights.copy()
        for u, v in removed:
            subgraph[u, v] = -np.inf
        try:
            mean, cycle = max_mean_cycle(subgraph)
        except ValueError:
            return
        heapq.heappush(queue, (-mean, next(tie_breaker), removed, cycle))

    push(frozenset())
    expansions = 0
    while queue and len(found) < count and expansions < max_expansions:
        negative_mean, _, removed, cycle = heapq.heappop(queue)
        expansions += 1
        edges = list(itertools.pairwise(cycle))
        key = frozenset(edges)
        if key not in seen_cycles:
            seen_cycles.add(key)
            found.append((-negative_mean, cycle))
        for edge in edges:
            push(removed | {edge})
    return found


@dataclass(frozen=True)
class RviResult:
    gain: float  # metres per decision
    gain_bracket: tuple[float, float]  # lower and upper bound on the gain at the last iteration
    iterations: int
    converged: bool


def relative_value_iteration(
    model: DeterministicModel, tau: float = 0.5, tolerance: float = 1e-12, max_iterations: int = 200_000
) -> RviResult:
    """Average-reward optimum of the deterministic model by relative value iteration.

    Bucket moves make the graph bipartite (every cycle has even length), so plain RVI would oscillate; the
    aperiodicity transform P → τP + (1 − τ)I keeps the gain and makes it converge. The gain lies between the
    smallest and largest change of the values in one iteration; we stop when those agree within `tolerance`.
    """
    reward, next_state = model.reward, model.next_state
    values = np.zeros(model.n_states)
    low, high = -math.inf, math.inf
    for iteration in range(1, max_iterations + 1):
        updated = (reward + tau * values[next_state]).max(axis=1) + (1.0 - tau) * values
        change = updated - values
        low, high = float(change.min()), float(change.max())
        values = updated - updated[0]  # relative to one state, so the values stay bounded
        if high - low < tolerance:
            return RviResult((low + high) / 2, (low, high), iteration, True)
    return RviResult((low + high) / 2, (low, high), max_iterations, False)


def discounted_policy(model: DeterministicModel, gamma: float, tolerance: float = 1e-13) -> np.ndarray:
    """Greedy policy (S,) of value iteration with discount `gamma` on the deterministic model."""
    reward, next_state = model.reward, model.next_state
    values = np.zeros(model.n_states)
    # Converged once the change shrinks below tolerance; the iteration contracts by gamma each step.
    for _ in range(int(math.log(tolerance) / math.log(gamma)) + 100):
        updated = (reward + gamma * values[next_state]).max(axis=1)
        done = np.abs(updated - values).max() < tolerance
        values = updated
        if done:
            break
    return np.argmax(reward + gamma * values[next_state], axis=1)


def follow_policy(model: DeterministicModel, policy: np.ndarray, start: int) -> tuple[list[int], list[int]]:
    """Follow `policy` in the model from `start` until a state repeats: (transient states, cycle states)."""
    path: list[int] = []
    position: dict[int, int] = {}
    state = start
    while state not in position:
        position[state] = len(path)
        path.append(state)
        state = int(model.next_state[state, policy[state]])
    return path[: position[state]], path[position[state] :]


# ----- executing in the simulator ----------------------------------------------------------------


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


# ----- the result and the solve ------------------------------------------------------------------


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
    markov: dict[str, float]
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
    def from_json(cls, data: dict[str, Any]) -> OracleResult:
        try:
            names = {f.name for f in dataclasses.fields(cls)} - {"from_cache"}
            result = cls(**{k: v for k, v in data.items() if k in names})
        except TypeError as exc:
            raise CrawlerError(f"not an oracle result: {exc}") from None
        result.cycle_start = (int(result.cycle_start[0]), int(result.cycle_start[1]))
        return result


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

    env = env_config.make()
    try:
        identity = {
            "oracle_version": ORACLE_VERSION,
            "mjcf_sha256": _model_file_digest(Path(env.physics.xml_file)),
            "env_config": dataclasses.asdict(env_config),
            # Settings EnvConfig leaves at CrawlerEnv's defaults: a change of those defaults must not hit old files.
            "env_effective": {
                "arm_range": env.arm_range,
                "hand_range": env.hand_range,
                "control_period": env.control_period,
                "settle_limit": env.settle_limit,
                "rest_speed": env.rest_speed,
            },
            "mujoco": mujoco.__version__,
            "walk_decisions": walk_decisions,
            "seed": seed,
            "gammas": [float(g) for g in gammas],
            "runners_up": runners_up,
        }
    finally:
        env.close()
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=str).encode()).hexdigest()


def _read_cache(path: Path, key: str) -> OracleResult | None:
    try:
        result = OracleResult.from_json(json.loads(path.read_text()))
    except (OSError, ValueError):  # missing, unreadable or corrupt: solve again
        return None
    if result.cache_key != key or result.oracle_version != ORACLE_VERSION:
        return None
    result.from_cache = True
    return result


def _write_cache(path: Path, result: OracleResult) -> None:
    """Write atomically; a cache we cannot write is skipped, never fatal."""
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomically(path, json.dumps(result.to_json(), indent=1))


def solve_oracle(
    env_config: EnvConfig,
    *,
    walk_decisions: int = 6000,
    seed: int = 0,
    gammas: tuple[float, ...] = DEFAULT_GAMMAS,
    runners_up: int = 5,
    use_cache: bool = True,
    cache_dir: Path | None = None,
) -> OracleResult:
    """Measure the model, find the best gait and its runners-up, execute them; cached on disk by `oracle_cache_key`.

    Args:
        env_config: the environment to solve.
        walk_decisions: length of the random walk that measures the model.
        seed: the walk's random seed.
        gammas: discounts whose greedy policies are compared with the optimum.
        runners_up: how many next-best distinct cycles to execute besides the optimal one.
        use_cache: read and write the cache (`cache_dir`, default `default_cache_dir()`).
    """
    if not isinstance(walk_decisions, int) or walk_decisions < 0:
        raise CrawlerError(f"walk_decisions must be a non-negative integer, got {walk_decisions!r}")
    gammas = tuple(float(g) for g in gammas)
    if not all(0.0 < g < 1.0 for g in gammas):
        raise CrawlerError(f"every discount must be in (0, 1), got {gammas}")
    if not isinstance(runners_up, int) or runners_up < 0:
        raise CrawlerError(f"runners_up must be a non-negative integer, got {runners_up!r}")
    key = oracle_cache_key(env_config, walk_decisions, seed, gammas, runners_up)
    cache_file = (cache_dir if cache_dir is not None else default_cache_dir()) / f"oracle-{key[:32]}.json"
    if use_cache:
        cached = _read_cache(cache_file, key)
        if cached is not None:
            return cached

    started = time.perf_counter()
    env = env_config.make()
    try:
        result = _solve(env, env_config, walk_decisions, seed, gammas, runners_up, key)
    finally:
        env.close()
    result.solve_seconds = time.perf_counter() - started
    # Normalise through JSON so a fresh result and one read back from the cache compare equal.
    result = OracleResult.from_json(json.loads(json.dumps(result.to_json())))
    if use_cache:
        _write_cache(cache_file, result)
    return result


def _solve(
    env: CrawlerEnv,
    env_config: EnvConfig,
    walk_decisions: int,
    seed: int,
    gammas: tuple[float, ...],
    runners_up: int,
    key: str,
) -> OracleResult:
    from crawler.experiment import policy_speed  # imported here: experiment may import this module

    walk = walk_model(env, walk_decisions, seed)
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
        executed, _ = policy_speed(env, policy, len(transient) + len(loop), _measure_cycles(len(loop)) * len(loop))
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
