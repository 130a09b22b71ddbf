"""Tests of policy search over gaits (`search`): its cycle edits, that a search from a known sub-optimal cycle on
a small deterministic lattice climbs to the best one, that windows score whole loops and every decision is
one of the agent's, and that a checkpoint taken mid-search resumes identically.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from test_learners import ModelSimulator, run_on_model, through_files

from learners import Agent, PolicySearchAgent, make_agent
from learners.cycles import (
    canonical,
    coarse_edits,
    fine_edits,
    follow,
    inverse_actions,
    random_fine_edit,
    reach_policy,
    walk,
)

# A crawler-like lattice: ARMS x HANDS states (arm, hand), actions arm up, arm down, hand up, hand down; a move
# off the lattice is illegal. Folding the hand (hand down) at arm 0 or 1 pulls the body: +1; unfolding it
# there pushes back: -1; every other move earns 0. The best cycle unfolds the hand at arm 2, lowers the arm,
# folds the whole hand (HANDS - 1 rewards) and raises the arm: (HANDS - 1) / (2 * HANDS) per decision.
ARMS, HANDS = 4, 6
MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))
BEST_MEAN = (HANDS - 1) / (2 * HANDS)


def lattice() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(next states, -1 for an illegal move; rewards; legal masks), each (ARMS * HANDS, 4)."""
    n_states = ARMS * HANDS
    next_states = np.full((n_states, 4), -1, dtype=np.int64)
    rewards = np.zeros((n_states, 4))
    for arm in range(ARMS):
        for hand in range(HANDS):
            state = arm * HANDS + hand
            for action, (d_arm, d_hand) in enumerate(MOVES):
                if 0 <= arm + d_arm < ARMS and 0 <= hand + d_hand < HANDS:
                    next_states[state, action] = (arm + d_arm) * HANDS + hand + d_hand
            if arm <= 1:
                rewards[state, 2], rewards[state, 3] = -1.0, 1.0
    return next_states, rewards, (next_states >= 0).astype(np.int8)


def square_agent(**settings: object) -> PolicySearchAgent:
    """An agent whose learnt policy runs the smallest pulling cycle, (2, 0) -> (2, 1) -> (1, 1) -> (1, 0): a
    quarter per decision. One-hot features, so its weights are the Q table; the search starts at once."""
    next_states, _, masks = lattice()
    predicted = np.where(next_states >= 0, next_states, np.arange(len(next_states))[:, None])  # illegal: stays
    agent = make_agent("search", len(next_states), 4, None, predicted, seed=0, learn_decisions=0, **settings)
    assert isinstance(agent, PolicySearchAgent)
    square = [2 * HANDS, 2 * HANDS + 1, HANDS + 1, HANDS]
    route = reach_policy(next_states, square, (2, 1, 3, 0))
    agent._weights[:] = np.eye(4)[route].ravel()
    agent._q_stale = True
    agent._legal_masks[:] = masks
    return agent


def run(agent: Agent, decisions: int, state: int = 0) -> tuple[list[int], int]:
    """(actions taken, final state) of ``decisions`` on the lattice from ``state``."""
    next_states, rewards, masks = lattice()
    actions = []
    for _ in range(decisions):
        action = agent.act(state, masks[state])
        following = int(next_states[state, action])
        agent.update(state, action, float(rewards[state, action]), following, masks[following])
        actions.append(action)
        state = following
    return actions, state


def greedy_mean(agent: Agent) -> float:
    """Mean reward per decision of the loop the greedy policy settles into from the middle of the lattice."""
    next_states, rewards, masks = lattice()
    policy = agent.greedy_policy(masks)
    state, seen = (ARMS // 2) * HANDS + HANDS // 2, []
    while state not in seen:
        seen.append(state)
        state = int(next_states[state, policy[state]])
    loop = seen[seen.index(state) :]
    return float(np.mean([rewards[s, policy[s]] for s in loop]))


def test_edits_of_a_lattice_cycle_are_its_neighbours() -> None:
    next_states, _, _ = lattice()
    inverse = inverse_actions(next_states)
    assert inverse.tolist() == [1, 0, 3, 2]
    start, actions = 2 * HANDS, (2, 1, 3, 0)  # the square above
    cycles = set()
    for start_walk, edited in [*coarse_edits(actions, inverse, (1,)), *fine_edits(actions, inverse)]:
        first = follow(next_states, start, start_walk)
        states = walk(next_states, first, edited) if first >= 0 else None
        if states is not None:
            cycles.add(tuple(canonical(states, edited)[0]))
    assert (HANDS, 2 * HANDS, 2 * HANDS + 1, 2 * HANDS + 2, HANDS + 2, HANDS + 1) in cycles  # the stroke grown
    assert (HANDS + 1, 2 * HANDS + 1, 2 * HANDS + 2, HANDS + 2) in cycles  # shifted one hand bucket up
    assert walk(next_states, 0, (3,)) is None  # off the lattice
    assert walk(next_states, 0, (0, 1, 0, 1)) is None  # revisits a state


def test_a_random_pair_edit_is_any_of_them() -> None:
    inverse, rng = np.array([1, 0, 3, 2]), np.random.default_rng(0)
    for actions in [(0, 1), (0, 0, 2, 1, 1, 3)]:
        drawn = {random_fine_edit(actions, inverse, rng) for _ in range(20_000)}
        assert drawn == set(fine_edits(actions, inverse))
    assert random_fine_edit((0,), np.array([1]), rng) is None  # no move has an opposite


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
    agent = PolicySearchAgent(3, 1, None, ring, seed=0, learn_decisions=0, warmup_loops=0, evaluation_decisions=4)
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
