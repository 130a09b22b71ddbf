"""Optimism in feature space (`learners/linucb.py`): the bound, the prior the seed draws, the move model."""

from __future__ import annotations

import numpy as np
import pytest

from learners import LearnerConfigError, LinUCB, make_agent


def _ring_task(n_states: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A ring of states, action 0 forward, 1 back, 2 stay; reward linear in 3 features, best = go forward."""
    moves = np.stack(
        [(np.arange(n_states) + 1) % n_states, (np.arange(n_states) - 1) % n_states, np.arange(n_states)], 1
    )
    features = np.zeros((n_states, 3, 3))
    features[:, 0, 0] = 1.0  # forward
    features[:, 1, 1] = 1.0  # back
    features[:, 2, 2] = 1.0  # stay
    rewards = features @ np.array([1.0, -1.0, 0.2])
    return moves, features, rewards


def _run(agent, moves: np.ndarray, rewards: np.ndarray, decisions: int) -> int:
    state, mask = 0, np.ones(3, dtype=np.int8)
    for _ in range(decisions):
        action = agent.act(state, mask)
        agent.update(state, action, float(rewards[state, action]), int(moves[state, action]), mask)
        state = int(moves[state, action])
    return int((agent.visit_counts() > 0).sum())


def test_features_let_it_skip_the_pairs_they_already_predict() -> None:
    moves, features, rewards = _ring_task()
    general = LinUCB(24, 3, features, moves, seed=0, feature_set="ring", reward_bound=1.0, beta=0.5)
    tabular = LinUCB(24, 3, None, moves, seed=0, reward_bound=1.0, beta=2.0)  # one-hot: plain R-max
    tried_general = _run(general, moves, rewards, 200)
    tried_tabular = _run(tabular, moves, rewards, 200)
    masks = np.ones((24, 3), dtype=np.int8)
    assert (general.greedy_policy(masks) == 0).all()  # the best cycle: always forward
    # Three feature directions, each learnt from one try: the ring's back and stay moves are never needed.
    assert tried_general <= 30 < tried_tabular
    # Forward is fitted from its tries; back, whose bound never beat forward's, was never tried at all.
    assert general.weights()[0] == pytest.approx(1.0, abs=0.1)
    assert general.visit_counts()[:, 1].sum() == 0


def test_the_bound_is_wide_exactly_where_features_are_unseen() -> None:
    moves, features, _ = _ring_task()
    agent = LinUCB(24, 3, features, moves, seed=0, feature_set="ring", reward_bound=1.0, beta=0.5)
    agent.act(0, np.ones(3, dtype=np.int8))
    agent.update(0, 0, 1.0, 1, np.ones(3, dtype=np.int8))
    widths = agent._widths
    assert np.all(widths[:, 0] < widths[:, 1]) and np.allclose(widths[:, 1], widths[:, 2])
    # The tried pair plans on its own sample; an untried forward pair on the prediction plus its bound.
    optimistic = agent.optimistic_rewards()
    assert optimistic[0, 0] == 1.0
    assert optimistic[5, 0] == pytest.approx(min(1.0, float(agent.weights()[0]) + 0.5 * widths[5, 0]))


def test_the_seed_draws_the_prior_and_nothing_else_differs() -> None:
    moves, features, _ = _ring_task()
    a, b = (LinUCB(24, 3, features, moves, seed=s, feature_set="ring") for s in (1, 2))
    assert not np.array_equal(a.weights(), b.weights())
    flat = LinUCB(24, 3, features, moves, seed=1, feature_set="ring", prior_noise=0.0)
    assert not flat.weights().any()


def test_move_model_is_checked_and_only_for_agents_that_plan_on_it() -> None:
    with pytest.raises(LearnerConfigError, match="move_model must be an integer array of shape"):
        LinUCB(4, 2, None, np.zeros((4, 3), dtype=np.int64))
    with pytest.raises(LearnerConfigError, match=r"next states in \[0, 4\)"):
        LinUCB(4, 2, None, np.full((4, 2), 7))
    with pytest.raises(LearnerConfigError, match="takes no move model"):
        make_agent("rmax", 4, 2, None, np.zeros((4, 2), dtype=np.int64))
    agent = make_agent("linucb", 4, 2, None, np.zeros((4, 2), dtype=np.int64))
    restored = LinUCB.from_state_dict(agent.state_dict())
    np.testing.assert_array_equal(restored._predicted_next_states, 0)


def test_without_a_move_model_an_untried_pair_is_its_bound_forever() -> None:
    agent = LinUCB(3, 2, None, None, seed=0, reward_bound=1.0, gamma=0.9, beta=10.0, prior_noise=0.0)
    np.testing.assert_allclose(agent.q_values(), 1.0 / (1.0 - 0.9))


def test_a_move_that_ends_the_episode_is_worth_its_reward_once() -> None:
    # State 0: action 0 ends the episode with reward 1, action 1 stays with reward 0.5. At gamma 0.9 staying is
    # worth 0.5 / 0.1 = 5, ending is worth 1: a terminal move must not count as its reward forever.
    agent = LinUCB(1, 2, None, None, seed=0, reward_bound=1.0, gamma=0.9, prior_noise=0.0)
    mask = np.ones(2, dtype=np.int8)
    agent.update(0, 0, 1.0, 0, mask, terminated=True)
    agent.update(0, 1, 0.5, 0, mask)
    np.testing.assert_allclose(agent.greedy_policy(mask[None, :]), [1])
    np.testing.assert_allclose(agent.q_values()[0], [1.0, 5.0])
    restored = LinUCB.from_state_dict(agent.state_dict())
    np.testing.assert_array_equal(restored.q_values(), agent.q_values())


def test_a_fresh_agent_plans_once_from_nothing_and_a_loaded_one_from_its_last_plan(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    moves, features, rewards = _ring_task()
    warm_starts: list[bool] = []
    plan = LinUCB._plan

    def recorded(agent: LinUCB, warm: bool = True) -> None:
        warm_starts.append(warm)
        plan(agent, warm)

    monkeypatch.setattr(LinUCB, "_plan", recorded)
    for decisions in (0, 10):  # a checkpoint of a fresh agent, and one made just after a re-plan
        agent = LinUCB(24, 3, features, moves, seed=0, feature_set="ring")
        assert warm_starts == [False]  # _start: the first plan, once
        _run(agent, moves, rewards, decisions)
        warm_starts.clear()
        restored = LinUCB.from_state_dict(agent.state_dict())
        assert warm_starts == [False, True]  # the agent from_state_dict builds, then the loaded one's rebuild
        np.testing.assert_array_equal(restored._policy, agent._policy)
        if decisions == 0:  # re-planned from the fresh agent's own plan: the same plan to the bit
            np.testing.assert_array_equal(restored.q_values(), agent.q_values())
        else:  # re-planned from the values of the last plan: the same up to rounding
            np.testing.assert_allclose(restored.q_values(), agent.q_values(), rtol=1e-14)
        warm_starts.clear()


def test_a_warm_start_carries_the_posterior_rescaled_and_refuses_other_features() -> None:
    moves, features, rewards = _ring_task()
    source = LinUCB(24, 3, features, moves, seed=0, feature_set="ring", reward_bound=1.0)
    _run(source, moves, rewards, 60)
    # A finer ring of the same task: twice the states, half the reward per move, the same features.
    fine_moves, fine_features, fine_rewards = _ring_task(48)
    warm = LinUCB(48, 3, fine_features, fine_moves, seed=1, feature_set="ring", reward_bound=0.5)
    warm.warm_start(source)
    np.testing.assert_allclose(warm.weights(), source.weights() * 0.5)
    assert (warm.visit_counts() == 0).all()  # the source's tried pairs were another grid's
    assert (warm.greedy_policy(np.ones((48, 3), dtype=np.int8)) >= 0).all()
    _run(warm, fine_moves, fine_rewards * 0.5, 50)
    assert warm.visit_counts()[:, 1:].sum() == 0  # it knows the way already: forward from the first move on
    with pytest.raises(LearnerConfigError, match="starts warm only from the same features"):
        LinUCB(48, 3, None, fine_moves, seed=1, reward_bound=0.5).warm_start(source)
    with pytest.raises(LearnerConfigError, match="starts warm only from a 'linucb', not 'rmax'"):
        warm.warm_start(make_agent("rmax", 24, 3))
