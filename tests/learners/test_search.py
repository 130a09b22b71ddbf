"""Policy search over gaits (`learners/search.py`) on a lattice task whose best cycle is known."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from learner_worlds import (
    HANDS,
    ModelSimulator,
    greedy_mean,
    lattice,
    run,
    run_on_model,
    square_agent,
    through_files,
)

from learners import Agent, Search, make_agent

BEST_MEAN = (HANDS - 1) / (2 * HANDS)


def test_search_climbs_from_a_sub_optimal_cycle_to_the_best() -> None:
    agent = square_agent(warmup_loops=0)
    assert greedy_mean(agent) == pytest.approx(0.25)
    run(agent, 1500)
    assert greedy_mean(agent) == pytest.approx(BEST_MEAN)
    assert agent._search_scores[0] == pytest.approx(BEST_MEAN)
    assert 0 < agent.improved_at <= 1500 and agent.decisions == 1500


def test_every_search_decision_is_in_a_window() -> None:
    # A window is paid for by decisions of the agent: the learning phase, the completed windows and the one
    # under way add up to every decision, and no candidate is scored without being run.
    agent = square_agent()
    lengths, since = [], 0
    next_states, rewards, masks = lattice()
    state = 0
    for decision in range(600):
        windows = agent.windows
        action = agent.act(state, masks[state])
        following = int(next_states[state, action])
        agent.update(state, action, float(rewards[state, action]), following, masks[following])
        state = following
        since += 1
        if agent.windows > windows:
            lengths.append(since)
            since = 0
        assert sum(lengths) + agent.window_decisions == decision + 1
    assert len(lengths) == agent.windows > 10
    assert min(lengths) >= 2 * 4  # a warm-up loop and a scored loop of the smallest cycle at least


@pytest.mark.parametrize("start", [0, 1, 2])
def test_a_window_scores_whole_loops(start: int) -> None:
    # A ring of 3 states that earns 3 on leaving state 0: 1 per decision over whole loops. Four decisions from
    # wherever scoring starts would score 0.75 or 1.5; the window scores the 6 (two loops) that cover 4.
    ring = np.array([[1], [2], [0]])
    agent = Search(3, 1, None, ring, seed=0, learn_decisions=0, warmup_loops=0, evaluation_decisions=4)
    mask = np.ones(1, dtype=np.int8)
    state, decisions = start, 0
    while agent.windows == 0:
        agent.update(state, agent.act(state, mask), 3.0 * (state == 0), (state + 1) % 3, mask)
        state, decisions = (state + 1) % 3, decisions + 1
    assert agent._search_scores[0] == 1.0 and decisions == 6


def test_a_checkpoint_mid_search_resumes_identically() -> None:
    straight, half = square_agent(), square_agent()
    actions, _ = run(straight, 700)
    first, state = run(half, 350)
    assert half.windows > 0 and half.best_length > 0
    resumed = Agent.from_state_dict(through_files(half.state_dict()))
    second, _ = run(resumed, 350, state)
    assert first + second == actions
    final = straight.state_dict()
    for key, array in resumed.state_dict()["arrays"].items():
        np.testing.assert_array_equal(array, final["arrays"][key], err_msg=key)
    assert resumed.state_dict()["rng"] == final["rng"]


def test_without_a_move_model_on_a_slippery_task_it_resumes_identically() -> None:
    # FrozenLake's moves are random: the graph is the moves seen, loops are rarely followed, windows fail.
    # The agent must still act legally, count every decision and resume bit-identically.
    env = gym.make("FrozenLake-v1", is_slippery=True)
    straight = make_agent("search", 16, 4, seed=4, learn_decisions=100)
    half = make_agent("search", 16, 4, seed=4, learn_decisions=100)
    run_on_model(straight, ModelSimulator(env, seed=0), 600)
    simulator = ModelSimulator(env, seed=0)
    run_on_model(half, simulator, 300)
    resumed = Agent.from_state_dict(through_files(half.state_dict()))
    run_on_model(resumed, simulator, 300)
    assert straight.windows > 0 and resumed.decisions == 600
    final = straight.state_dict()
    for key, array in resumed.state_dict()["arrays"].items():
        np.testing.assert_array_equal(array, final["arrays"][key], err_msg=key)
