"""The behaviour every agent shares (`learners/base.py`): learning the toy tasks, checkpoints, masks and RNG use,
argument checks and NaN guards.
"""

from __future__ import annotations

import json
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from learner_worlds import (
    ModelSimulator,
    exact_policy_values,
    model_tables,
    run_on_model,
    through_files,
    train_on_gym,
    value_iteration,
)

from learners import (
    AGENTS,
    Agent,
    Explore,
    InvalidMaskError,
    LearnerConfigError,
    NonFiniteRewardError,
    QLearning,
    RMax,
    make_agent,
)

TASKS: dict[str, tuple[str, dict[str, Any], float, int]] = {
    # name: (gym id, make kwargs, gamma, start state)
    "cliff": ("CliffWalking-v1", {"max_episode_steps": 200}, 0.95, 36),
    "lake": ("FrozenLake-v1", {"is_slippery": False}, 0.9, 0),
    "slippery_lake": ("FrozenLake-v1", {"is_slippery": True}, 0.99, 0),
}


# (agent, task, training steps, hyperparameters, allowed shortfall of V^pi(start) below V*(start)).
# Trailing comments: V^pi shortfall measured over seeds 0-9 on this machine (worst / median); seed 0 runs.
# Cliff: V* = -9.733 (gamma 0.95); the next-best path gives -10.73, so 0.5 demands the optimal path.
# Lake: V* = 0.5905 (gamma 0.9); tolerance 1e-9 demands the optimal policy's value exactly.
# Slippery lake: V* = 0.5420 (gamma 0.99); the action gaps there are ~0.01, so small shortfalls are common.
# The exploration-function agent is the weak one on it: its Q carries the bonuses of the TD target, which
# favour long non-terminating wandering over reaching the goal until the counts grow large (default k =
# 100 scored 0 after 50k steps; k = 1 is used here).
LEARNING_CASES = [
    ("qlearning", "cliff", 10_000, {}, 0.5),  # 0.0 / 0.0
    ("explore", "cliff", 20_000, {}, 0.5),  # 0.0 / 0.0 (at 10k steps: 10.27 on all seeds, still looping)
    ("rmax", "cliff", 2_000, {}, 0.5),  # 0.0 / 0.0
    ("qlearning", "lake", 2_000, {}, 1e-9),  # 0.0 / 0.0
    ("explore", "lake", 5_000, {}, 1e-9),  # 0.0 / 0.0 (at 2k steps: 0.59, not there yet)
    ("rmax", "lake", 1_000, {}, 1e-9),  # 0.0 / 0.0
    ("qlearning", "slippery_lake", 100_000, {"alpha": 0.05}, 0.1),  # 0.060 / 0.0 (50k, alpha 0.1: 0.097)
    ("explore", "slippery_lake", 50_000, {"k": 1.0, "alpha": 0.1}, 0.3),  # 0.203 / 0.060
    ("rmax", "slippery_lake", 20_000, {"known_visits": 40}, 0.08),  # 0.0 / 0.0 (10k, m = 30: 0.060)
]


@pytest.mark.parametrize(
    ("agent_name", "task", "steps", "hyperparameters", "tolerance"),
    LEARNING_CASES,
    ids=[f"{case[0]}-{case[1]}" for case in LEARNING_CASES],
)
def test_greedy_policy_near_optimal(
    agent_name: str, task: str, steps: int, hyperparameters: dict[str, Any], tolerance: float
) -> None:
    env_id, env_kwargs, gamma, start = TASKS[task]
    env = gym.make(env_id, **env_kwargs)
    transitions, rewards = model_tables(env)
    optimal = value_iteration(transitions, rewards, gamma).max(axis=1)[start]
    agent = make_agent(agent_name, *rewards.shape, seed=0, gamma=gamma, **hyperparameters)

    train_on_gym(agent, env, steps, seed=0)

    masks = np.ones(rewards.shape, dtype=np.int8)
    achieved = exact_policy_values(transitions, rewards, gamma, agent.greedy_policy(masks))[start]
    assert achieved >= optimal - tolerance, f"V^pi(start) = {achieved:.4f}, V*(start) = {optimal:.4f}"
    assert np.isfinite(agent.q_values()).all()
    assert agent.decisions == steps


@pytest.mark.parametrize("agent_name", sorted(AGENTS))
def test_state_dict_round_trip_continues_identically(agent_name: str) -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    original = make_agent(agent_name, 16, 4, seed=3)
    run_on_model(original, ModelSimulator(env, seed=1), 500)

    saved = through_files(original.state_dict())
    restored = make_agent(agent_name, 16, 4, seed=99)  # a different seed: everything must come from saved
    restored.load_state_dict(saved)
    rebuilt = Agent.from_state_dict(saved)
    assert type(rebuilt) is type(original)

    actions = [run_on_model(agent, ModelSimulator(env, seed=2), 500) for agent in (original, restored, rebuilt)]
    assert actions[0] == actions[1] == actions[2]
    masks = np.ones((16, 4), dtype=np.int8)
    policies = [agent.greedy_policy(masks) for agent in (original, restored, rebuilt)]
    assert (policies[0] == policies[1]).all() and (policies[0] == policies[2]).all()
    final = [agent.state_dict() for agent in (original, restored, rebuilt)]
    for other in final[1:]:
        assert other["config"] == final[0]["config"]
        assert other["rng"] == final[0]["rng"]
        assert other["decisions"] == final[0]["decisions"] == 1000
        for key, array in final[0]["arrays"].items():
            assert other["arrays"][key].dtype == array.dtype
            np.testing.assert_array_equal(other["arrays"][key], array, err_msg=key)


def test_load_state_dict_rejects_mismatches() -> None:
    saved = QLearning(16, 4, seed=0).state_dict()
    with pytest.raises(LearnerConfigError, match="qlearning"):
        Explore(16, 4).load_state_dict(saved)
    with pytest.raises(LearnerConfigError, match="n_states"):
        QLearning(17, 4).load_state_dict(saved)
    with pytest.raises(LearnerConfigError, match="n_actions"):
        QLearning(16, 3).load_state_dict(saved)
    bad_shape = {**saved, "arrays": {**saved["arrays"], "q": np.zeros((4, 16))}}
    with pytest.raises(LearnerConfigError, match="shape"):
        QLearning(16, 4).load_state_dict(bad_shape)
    missing = {**saved, "arrays": {k: v for k, v in saved["arrays"].items() if k != "counts"}}
    with pytest.raises(LearnerConfigError, match="arrays"):
        QLearning(16, 4).load_state_dict(missing)
    unknown = {**saved, "config": {**saved["config"], "lambda": 0.9}}
    with pytest.raises(LearnerConfigError):
        QLearning(16, 4).load_state_dict(unknown)


def test_state_dict_is_json_and_numeric() -> None:
    for agent_class in AGENTS.values():
        agent = agent_class(5, 3, seed=0)
        state = agent.state_dict()
        json.dumps({key: value for key, value in state.items() if key != "arrays"})
        assert all(array.dtype.kind in "iuf" for array in state["arrays"].values())
        assert json.loads(json.dumps(agent.hyperparameters())) == agent.hyperparameters()


@pytest.mark.parametrize("agent_name", sorted(AGENTS))
def test_masks_respected_at_every_step(agent_name: str) -> None:
    n_states, n_actions = 8, 4
    world = np.random.default_rng(5)
    next_states = world.integers(n_states, size=(n_states, n_actions))
    agent = make_agent(agent_name, n_states, n_actions, seed=0)

    def random_mask(state: int) -> np.ndarray:
        if state == 0:  # a state with a single legal action
            return np.array([0, 0, 1, 0], dtype=np.int8)
        mask = (world.random(n_actions) < 0.5).astype(np.int8)
        mask[world.integers(n_actions)] = 1
        return mask

    state, mask = 1, random_mask(1)
    for _ in range(2_000):
        action = agent.act(state, mask)
        assert mask[action] == 1
        assert mask[agent.greedy_action(state, mask)] == 1
        next_state = int(next_states[state, action])
        next_mask = random_mask(next_state)
        agent.update(state, action, float(world.normal()), next_state, next_mask)
        state, mask = next_state, next_mask
    assert agent.visit_counts()[0, 2] > 0 and agent.visit_counts()[0, [0, 1, 3]].sum() == 0
    masks = np.stack([random_mask(s) for s in range(n_states)])
    policy = agent.greedy_policy(masks)
    assert (masks[np.arange(n_states), policy] == 1).all()
    with pytest.raises(InvalidMaskError):
        agent.act(1, np.zeros(n_actions, dtype=np.int8))
    with pytest.raises(InvalidMaskError):
        agent.act(1, np.ones(n_actions + 1, dtype=np.int8))


def test_greedy_policy_breaks_ties_low_and_leaves_rng_alone() -> None:
    for agent_class in AGENTS.values():
        agent = agent_class(3, 4, seed=0)
        before = agent.rng.bit_generator.state
        masks = np.array([[1, 1, 1, 1], [0, 1, 1, 1], [0, 0, 0, 1]], dtype=np.int8)
        assert agent.greedy_policy(masks).tolist() == [0, 1, 3]
        assert agent.rng.bit_generator.state == before


def test_random_tie_breaking_is_seeded() -> None:
    mask = np.ones(4, dtype=np.int8)
    first = [QLearning(1, 4, seed=7, epsilon=0.0).greedy_action(0, mask) for _ in range(1)]
    runs = []
    for _ in range(2):
        agent = QLearning(1, 4, seed=7, epsilon=0.0)
        runs.append([agent.greedy_action(0, mask) for _ in range(50)])
    assert runs[0] == runs[1]
    assert first[0] == runs[0][0]
    assert len(set(runs[0])) == 4  # all tied actions get picked


def test_exploration_levels() -> None:
    linear = QLearning(
        2, 2, seed=0, epsilon_schedule="linear", epsilon=1.0, epsilon_final=0.1, epsilon_decay_decisions=100
    )
    exponential = QLearning(
        2, 2, seed=0, epsilon_schedule="exponential", epsilon=1.0, epsilon_final=0.1, epsilon_decay_decisions=100
    )
    bonus = Explore(2, 2, seed=0, k=2.0)
    model = RMax(2, 2, seed=0)
    assert linear.exploration_level() == 1.0 and bonus.exploration_level() == 2.0
    assert model.exploration_level() == 1.0
    mask = np.ones(2, dtype=np.int8)
    for step in range(200):
        for agent in (linear, exponential, bonus, model):
            agent.update(step % 2, (step // 2) % 2, 0.0, (step + 1) % 2, mask)
        if step == 49:
            assert linear.exploration_level() == pytest.approx(0.55)
            assert exponential.exploration_level() == pytest.approx(0.1 + 0.9 * np.exp(-0.5))
    assert linear.exploration_level() == pytest.approx(0.1)
    assert bonus.exploration_level() == pytest.approx(2.0 / 51.0)  # 50 visits per pair
    assert model.exploration_level() == 0.0


INVALID = [
    ("qlearning", {"epsilon": 1.5}),
    ("qlearning", {"epsilon": -0.1}),
    ("qlearning", {"epsilon_final": 2.0}),
    ("qlearning", {"epsilon_schedule": "cosine"}),
    ("qlearning", {"epsilon_decay_decisions": 0}),
    ("qlearning", {"alpha": 0.0}),
    ("qlearning", {"alpha": 1.5}),
    ("qlearning", {"alpha_schedule": "adam"}),
    ("qlearning", {"omega": 0.5}),
    ("qlearning", {"omega": 1.1}),
    ("qlearning", {"gamma": 1.0}),
    ("qlearning", {"gamma": -0.1}),
    ("qlearning", {"initial_q": float("nan")}),
    ("qlearning", {"epsilon": "0.5"}),
    ("explore", {"k": -1.0}),
    ("explore", {"reward_bound": 0.0}),
    ("explore", {"gamma": 1.0}),
    ("explore", {"alpha": 0.0}),
    ("explore", {"alpha_schedule": "nope"}),
    ("explore", {"omega": 0.3}),
    ("explore", {"initial_q": float("inf")}),
    ("rmax", {"reward_bound": -1.0}),
    ("rmax", {"gamma": 1.0}),
    ("rmax", {"known_visits": 0}),
    ("rmax", {"known_visits": 1.5}),
    ("rmax", {"bonus_beta": -0.1}),
    ("rmax", {"replan_every": 0}),
    ("qlearning", {"lambda_": 0.9}),  # unknown hyperparameter
    ("nosuchagent", {}),
]


@pytest.mark.parametrize(("agent_name", "hyperparameters"), INVALID, ids=[f"{a}-{h}" for a, h in INVALID])
def test_invalid_hyperparameters_rejected(agent_name: str, hyperparameters: dict[str, Any]) -> None:
    # The message names what to change: the hyperparameter of the case, or the unknown agent.
    name = next(iter(hyperparameters), agent_name)
    with pytest.raises(LearnerConfigError, match=name):
        make_agent(agent_name, 4, 2, **hyperparameters)


def test_error_messages_say_what_to_change() -> None:
    with pytest.raises(LearnerConfigError, match=r"epsilon must be in \[0, 1\], got 1.5"):
        QLearning(4, 2, epsilon=1.5)
    with pytest.raises(LearnerConfigError, match=r"valid: .*epsilon"):
        make_agent("qlearning", 4, 2, epsilonn=0.5)
    with pytest.raises(
        LearnerConfigError, match="approx, explore, gp, informed, linucb, lspi, qlearning, rmax, search"
    ):
        make_agent("dqn", 4, 2)
    with pytest.raises(LearnerConfigError, match="n_states"):
        QLearning(0, 2)


@pytest.mark.parametrize("agent_name", sorted(AGENTS))
@pytest.mark.parametrize("reward", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_reward_rejected_without_side_effects(agent_name: str, reward: float) -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    agent = make_agent(agent_name, 16, 4, seed=0)
    run_on_model(agent, ModelSimulator(env, seed=0), 200)
    before = agent.state_dict()
    with pytest.raises(NonFiniteRewardError):
        agent.update(0, 1, reward, 4, np.ones(4, dtype=np.int8))
    after = agent.state_dict()
    assert after["decisions"] == before["decisions"] and after["rng"] == before["rng"]
    for key, array in before["arrays"].items():
        np.testing.assert_array_equal(after["arrays"][key], array, err_msg=key)
    assert np.isfinite(agent.q_values()).all()


def test_an_agent_without_a_warm_start_refuses_one() -> None:
    agent = make_agent("qlearning", 4, 2)
    with pytest.raises(LearnerConfigError, match="agent 'qlearning' cannot start warm"):
        agent.warm_start(make_agent("qlearning", 9, 2))
