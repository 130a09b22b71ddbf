"""Learning-speed regression tests on Crawler-v0 (default 9 x 13 buckets), against the oracle's yardstick.

Fixed seeds (0-9 for rmax, 0-3 for the slower 10,000-decision model-free runs), default hyperparameters, the one
training loop (through the sweep engine, as `crawler compare`). Thresholds sit at a margin from the figures
measured on this machine, quoted per test.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crawler.envs import EnvConfig
from crawler.envs.gaits import SPEED_RESOLUTION
from crawler.oracle import yardstick as yardstick_of
from crawler.studies import Backend, Comparison, ResultsTable, SweepSpec, run_sweep

# Minutes of physics (the default robot's oracle, then 10 rmax and 8 model-free runs): `pytest -m "not slow"`
# leaves the module out.
pytestmark = pytest.mark.slow

SEEDS = list(range(10))
# 10,000 decisions each, the suite's largest cost: 4 seeds. Measured 2026-12-18 on seeds 0-5 (10,000 decisions):
# seed:                0      1      2      3      4      5
# explore   stable  10,000  9,800  8,600  8,700  9,700  9,300   forward 1,300 300 100 200 300 200
#           regret   58.32  54.75  54.69  53.30  55.45  51.82 m final 94-98 %
# qlearning stable   8,900  7,100  7,500  8,100  7,400  6,800   forward 300 100 100 800 100 200
#           regret   87.68  88.17  85.64  89.22  86.75  87.21 m final 93-94 %
MODEL_FREE_SEEDS = list(range(4))
LINUCB_SEEDS = list(range(6))
LINUCB_FINE_DECISIONS = 2500


@pytest.fixture(scope="module")
def yardstick() -> float:
    # Measured: 9.559 mm per decision (the 14-move optimal cycle, executed).
    return yardstick_of(EnvConfig())


def _compare(
    folder: Path,
    agents: list[str],
    seeds: list[int],
    decisions: int,
    yardstick: float,
    eval_interval: int = 100,
    env_config: EnvConfig | None = None,
) -> Comparison:
    """agents × seeds as `crawler compare` runs them: a sweep whose only axis is the agent, on 2 workers."""
    spec = SweepSpec({"agent": agents}, seeds, decisions, eval_interval, env_config=env_config or EnvConfig())
    return run_sweep(spec, ResultsTable(folder / "results.csv"), Backend("local", 2), lambda _: yardstick).comparison()


@pytest.fixture(scope="module")
def rmax(yardstick: float, tmp_path_factory: pytest.TempPathFactory) -> Comparison:
    return _compare(tmp_path_factory.mktemp("rmax"), ["rmax"], SEEDS, 1500, yardstick)


@pytest.fixture(scope="module")
def model_free(yardstick: float, tmp_path_factory: pytest.TempPathFactory) -> Comparison:
    return _compare(tmp_path_factory.mktemp("model_free"), ["explore", "qlearning"], MODEL_FREE_SEEDS, 10000, yardstick)


FINE = EnvConfig(arm_buckets=17, hand_buckets=25)


@pytest.fixture(scope="module")
def fine_yardstick() -> float:
    # Measured: 4.757 mm per decision (a 20-move 3 x 7 stroke found by the local search). Solved once per suite:
    # test_yardstick.py solves the same robot, and the session's oracle cache is shared by every worker.
    return yardstick_of(FINE)


@pytest.fixture(scope="module")
def linucb(yardstick: float, tmp_path_factory: pytest.TempPathFactory) -> Comparison:
    return _compare(tmp_path_factory.mktemp("linucb"), ["linucb"], LINUCB_SEEDS, 800, yardstick, eval_interval=25)


@pytest.fixture(scope="module")
def linucb_fine(fine_yardstick: float, tmp_path_factory: pytest.TempPathFactory) -> Comparison:
    folder = tmp_path_factory.mktemp("linucb_fine")
    return _compare(folder, ["linucb"], LINUCB_SEEDS, LINUCB_FINE_DECISIONS, fine_yardstick, 50, FINE)


def _per_seed(comparison: Comparison, agent: str, field: str) -> np.ndarray:
    values = [getattr(r, field) for r in comparison.results if r.agent == agent]
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def test_yardstick_is_the_known_optimal_gait(yardstick: float) -> None:
    assert 0.0085 < yardstick < 0.0105


def test_rmax_is_stable_at_90_percent_within_a_few_hundred_decisions(rmax: Comparison) -> None:
    # Measured (seeds 0-9): stable at >= 90 % from 200-500 decisions, median 300, 10 of 10 seeds; final speed
    # 100 % of the yardstick on every seed. Issue target: median <= 1,500, 19/20 within 3,000.
    stable = _per_seed(rmax, "rmax", "decisions_to_stable")
    assert np.isfinite(stable).sum() >= 9
    assert np.nanmedian(stable) <= 600
    assert np.median(_per_seed(rmax, "rmax", "final_fraction")) >= 0.95


def test_every_agent_learns_a_forward_gait_quickly(rmax: Comparison, model_free: Comparison) -> None:
    # Measured first forward greedy gait (> 0.5 mm/decision): rmax median 100 (100-300, seeds 0-9); seeds 0-3:
    # explore median 250 (100-1,300), qlearning median 200 (100-800).
    for comparison, agent, limit in ((rmax, "rmax", 300), (model_free, "explore", 800), (model_free, "qlearning", 600)):
        forward = _per_seed(comparison, agent, "decisions_to_forward")
        assert np.isfinite(forward).all(), agent
        assert np.median(forward) <= limit, agent


def test_model_free_agents_reach_most_of_the_optimal_speed(model_free: Comparison) -> None:
    # Measured after 10,000 decisions, seeds 0-3: final greedy speed median 94 % (qlearning 94 %; explore,
    # 94-98 %); stable at >= 90 % on 4/4 seeds for both, but late: qlearning from 7,100-8,900, explore from
    # 8,600-10,000. On seeds 0-9 earlier: 7/10 (qlearning) and 5/10 (explore).
    for agent, reached_at_least in (("qlearning", 3), ("explore", 2)):
        assert np.median(_per_seed(model_free, agent, "final_fraction")) >= 0.8, agent
        assert np.isfinite(_per_seed(model_free, agent, "decisions_to_stable")).sum() >= reached_at_least, agent


def test_exploration_pays_off(rmax: Comparison, model_free: Comparison, yardstick: float) -> None:
    # What the measurements show, on the same seeds:
    # - the exploration function pays far less regret than epsilon-greedy (epsilon = 0.8 keeps wandering):
    #   median 54.7 m against 87.9 m after 10,000 decisions (seeds 0-3); every explore seed below every
    #   qlearning seed;
    # - but it does NOT reach a stable 90 % gait sooner (8,600-10,000 against 7,100-8,900), so that is not asserted;
    # - the model-based agent beats both on both: regret 4.6 m after 1,500 decisions (and 4.5 m after 10,000).
    explore_regret = _per_seed(model_free, "explore", "cumulative_regret")
    qlearning_regret = _per_seed(model_free, "qlearning", "cumulative_regret")
    assert np.median(explore_regret) < 0.8 * np.median(qlearning_regret)
    rmax_regret = _per_seed(rmax, "rmax", "cumulative_regret")
    assert np.median(rmax_regret) < 0.25 * np.median(explore_regret)
    rmax_stable = np.nan_to_num(_per_seed(rmax, "rmax", "decisions_to_stable"), nan=1500)
    for agent in ("explore", "qlearning"):
        stable = np.nan_to_num(_per_seed(model_free, agent, "decisions_to_stable"), nan=10000)
        assert np.median(rmax_stable) * 5 < np.median(stable), agent


def test_linucb_is_stable_at_90_percent_within_a_few_hundred_decisions(linucb: Comparison) -> None:
    # Measured (seeds 0-5, 800 decisions, evaluated every 25): stable at 90 % from 175-300, median 275, 6 of 6;
    # final 100 % on every seed. Held out (seeds 200-219, 2,000 decisions): median 250, 20/20. Limit: 2x the median.
    stable = _per_seed(linucb, "linucb", "decisions_to_stable")
    assert np.isfinite(stable).sum() >= 5
    assert np.nanmedian(stable) <= 550
    assert np.median(_per_seed(linucb, "linucb", "final_fraction")) >= 0.9


def test_linucb_learns_the_fine_grid(linucb_fine: Comparison) -> None:
    # Measured at 17 x 25 (seeds 0-5, 2,500 decisions, evaluated every 50): stable at 90 % from 900-1,500, median
    # 1,125, 6 of 6; final 93-100 %. Held out (seeds 200-219, 4,000 decisions): median 1,150, 18/20.
    # Limit: 2x the median.
    stable = np.nan_to_num(_per_seed(linucb_fine, "linucb", "decisions_to_stable"), nan=LINUCB_FINE_DECISIONS)
    assert (stable < LINUCB_FINE_DECISIONS).sum() >= 5
    assert np.median(stable) <= 2250


def test_no_fine_grid_run_ends_above_the_yardstick(linucb_fine: Comparison, fine_yardstick: float) -> None:
    # 17 x 25 is where earlier oracles were beaten (by 10-24 %): no final greedy gait, run over the yardstick's
    # steady window, may be faster than it. Not vacuous: linucb ends at 93-100 % (seeds 0-5), so a yardstick
    # that missed a faster gait would show. (test_yardstick.py holds mass x 2 the same way, with rmax.)
    speeds = _per_seed(linucb_fine, "linucb", "final_gait_speed")
    assert speeds.max() <= fine_yardstick + SPEED_RESOLUTION, f"a learned gait beat the yardstick: {speeds}"
    assert np.median(speeds) >= 0.85 * fine_yardstick, speeds
