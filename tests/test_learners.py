"""Tests of the tabular learners: learning on Gymnasium toy tasks checked against value iteration,
Q-learning's convergence to Q*, checkpoints, action masks, argument checks and NaN guards.
"""

from __future__ import annotations

import inspect
import io
import json
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from learners import (
    AGENTS,
    Agent,
    ExplorationQAgent,
    InvalidMaskError,
    LearnerConfigError,
    NonFiniteRewardError,
    OptimisticModelAgent,
    QLearningAgent,
    TDAgent,
    hyperparameter_docs,
    hyperparameter_names,
    make_agent,
)

# ----- exact solutions of the toy tasks -----------------------------------------------------------


def model_tables(env: gym.Env) -> tuple[np.ndarray, np.ndarray]:
    """(S, A, S) probabilities of reaching a *non-terminal* next state, and (S, A) expected rewards."""
    model = env.unwrapped.P
    n_states, n_actions = len(model), len(model[0])
    transitions = np.zeros((n_states, n_actions, n_states))
    rewards = np.zeros((n_states, n_actions))
    for state in range(n_states):
        for action in range(n_actions):
            for probability, next_state, reward, terminated in model[state][action]:
                rewards[state, action] += probability * reward
                if not terminated:  # terminal next states are worth 0
                    transitions[state, action, next_state] += probability
    return transitions, rewards


def value_iteration(transitions: np.ndarray, rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Q* to 1e-12."""
    values = np.zeros(transitions.shape[0])
    while True:
        q = rewards + gamma * transitions @ values
        if np.abs(q.max(axis=1) - values).max() < 1e-12:
            return q
        values = q.max(axis=1)


def policy_values(transitions: np.ndarray, rewards: np.ndarray, gamma: float, policy: np.ndarray) -> np.ndarray:
    """Exact V^pi by one linear solve."""
    states = np.arange(transitions.shape[0])
    system = np.eye(len(states)) - gamma * transitions[states, policy]
    return np.linalg.solve(system, rewards[states, policy])


def train_on_gym(agent: Agent, env: gym.Env, steps: int, seed: int) -> None:
    """The episodic loop: pass ``terminated``, reset on terminated or truncated; every action legal."""
    state, _ = env.reset(seed=seed)
    mask = np.ones(env.action_space.n, dtype=np.int8)
    for _ in range(steps):
        action = agent.act(int(state), mask)
        next_state, reward, terminated, truncated, _ = env.step(action)
        agent.update(int(state), action, float(reward), int(next_state), mask, terminated=terminated)
        state = next_state
        if terminated or truncated:
            state, _ = env.reset()


class ModelSimulator:
    """Samples transitions of a Gymnasium toy-text model with its own RNG, so two agents can be
    fed exactly the same transitions."""

    def __init__(self, env: gym.Env, seed: int) -> None:
        self.model = env.unwrapped.P
        self.rng = np.random.default_rng(seed)
        self.state = 0

    def step(self, action: int) -> tuple[int, float, int, bool]:
        outcomes = self.model[self.state][action]
        probabilities = np.array([outcome[0] for outcome in outcomes])
        index = int(self.rng.choice(len(outcomes), p=probabilities / probabilities.sum()))
        _, next_state, reward, terminated = outcomes[index]
        state, self.state = self.state, 0 if terminated else int(next_state)
        return state, float(reward), int(next_state), bool(terminated)


def run_on_model(agent: Agent, simulator: ModelSimulator, steps: int) -> list[int]:
    mask = np.ones(4, dtype=np.int8)
    actions = []
    for _ in range(steps):
        action = agent.act(simulator.state, mask)
        state, reward, next_state, terminated = simulator.step(action)
        agent.update(state, action, reward, next_state, mask, terminated=terminated)
        actions.append(action)
    return actions


# ----- learning -------------------------------------------------------------------------------------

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
    achieved = policy_values(transitions, rewards, gamma, agent.greedy_policy(masks))[start]
    assert achieved >= optimal - tolerance, f"V^pi(start) = {achieved:.4f}, V*(start) = {optimal:.4f}"
    assert np.isfinite(agent.q_values()).all()
    assert agent.decisions == steps


# 1/N is the sample mean, yet it converges notoriously slowly when gamma is near 1 (measured at gamma = 0.9:
# max error 0.31-0.34 after 30k steps, 0.10-0.12 after 300k, 3 seeds). Hence gamma = 0.5 for it here.
# Measured max |Q - Q*| over 10 seeds: inverse_count 0.032 (median 0.019); polynomial 0.0037 (median
# 0.0005); constant 3e-16 (a constant step is exact on a deterministic task).
Q_STAR_CASES = [
    ("inverse_count", 0.5, 30_000, 0.06),
    ("polynomial", 0.9, 100_000, 0.02),
    ("constant", 0.9, 30_000, 1e-9),
]


@pytest.mark.parametrize(
    ("alpha_schedule", "gamma", "steps", "tolerance"), Q_STAR_CASES, ids=[case[0] for case in Q_STAR_CASES]
)
def test_q_learning_converges_to_q_star(alpha_schedule: str, gamma: float, steps: int, tolerance: float) -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    transitions, rewards = model_tables(env)
    q_star = value_iteration(transitions, rewards, gamma)
    agent = QLearningAgent(16, 4, seed=0, alpha_schedule=alpha_schedule, gamma=gamma)

    train_on_gym(agent, env, steps, seed=0)

    visited = agent.visit_counts() > 0
    # Every pair of every non-terminal state reachable from the start is visited (terminal states
    # are only entered by done transitions, so the search below never adds them).
    reachable = {0}
    frontier = [0]
    while frontier:
        state = frontier.pop()
        for action in range(4):
            for _, next_state, _, done in env.unwrapped.P[state][action]:
                if not done and next_state not in reachable:
                    reachable.add(next_state)
                    frontier.append(next_state)
    for state in reachable:
        assert visited[state].all(), f"state {state} not fully explored"
    error = np.abs(agent.q_values() - q_star)[visited].max()
    assert error < tolerance, f"max |Q - Q*| over visited pairs = {error:.4f}"


# ----- checkpoints ----------------------------------------------------------------------------------


def through_files(state: dict[str, Any]) -> dict[str, Any]:
    """Send the arrays through np.savez / np.load(allow_pickle=False) and the rest through JSON."""
    buffer = io.BytesIO()
    np.savez(buffer, **state["arrays"])
    buffer.seek(0)
    with np.load(buffer, allow_pickle=False) as loaded:
        arrays = {key: loaded[key] for key in loaded.files}
    rest = json.loads(json.dumps({key: value for key, value in state.items() if key != "arrays"}))
    return {**rest, "arrays": arrays}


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
    saved = QLearningAgent(16, 4, seed=0).state_dict()
    with pytest.raises(LearnerConfigError, match="qlearning"):
        ExplorationQAgent(16, 4).load_state_dict(saved)
    with pytest.raises(LearnerConfigError, match="n_states"):
        QLearningAgent(17, 4).load_state_dict(saved)
    with pytest.raises(LearnerConfigError, match="n_actions"):
        QLearningAgent(16, 3).load_state_dict(saved)
    bad_shape = {**saved, "arrays": {**saved["arrays"], "q": np.zeros((4, 16))}}
    with pytest.raises(LearnerConfigError, match="shape"):
        QLearningAgent(16, 4).load_state_dict(bad_shape)
    missing = {**saved, "arrays": {k: v for k, v in saved["arrays"].items() if k != "counts"}}
    with pytest.raises(LearnerConfigError, match="arrays"):
        QLearningAgent(16, 4).load_state_dict(missing)
    unknown = {**saved, "config": {**saved["config"], "lambda": 0.9}}
    with pytest.raises(LearnerConfigError):
        QLearningAgent(16, 4).load_state_dict(unknown)


def test_state_dict_is_json_and_numeric() -> None:
    for agent_class in AGENTS.values():
        agent = agent_class(5, 3, seed=0)
        state = agent.state_dict()
        json.dumps({key: value for key, value in state.items() if key != "arrays"})
        assert all(array.dtype.kind in "iuf" for array in state["arrays"].values())
        assert json.loads(json.dumps(agent.hyperparameters())) == agent.hyperparameters()


# ----- masks, RNG use ------------------------------------------------------------------------------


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
    first = [QLearningAgent(1, 4, seed=7, epsilon=0.0).greedy_action(0, mask) for _ in range(1)]
    runs = []
    for _ in range(2):
        agent = QLearningAgent(1, 4, seed=7, epsilon=0.0)
        runs.append([agent.greedy_action(0, mask) for _ in range(50)])
    assert runs[0] == runs[1]
    assert first[0] == runs[0][0]
    assert len(set(runs[0])) == 4  # all tied actions get picked


def test_exploration_levels() -> None:
    linear = QLearningAgent(
        2, 2, seed=0, epsilon_schedule="linear", epsilon=1.0, epsilon_final=0.1, epsilon_decay_decisions=100
    )
    exponential = QLearningAgent(
        2, 2, seed=0, epsilon_schedule="exponential", epsilon=1.0, epsilon_final=0.1, epsilon_decay_decisions=100
    )
    bonus = ExplorationQAgent(2, 2, seed=0, k=2.0)
    model = OptimisticModelAgent(2, 2, seed=0)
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


# ----- argument checks and NaN guards -------------------------------------------------------------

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
        QLearningAgent(4, 2, epsilon=1.5)
    with pytest.raises(LearnerConfigError, match=r"valid: .*epsilon"):
        make_agent("qlearning", 4, 2, epsilonn=0.5)
    with pytest.raises(LearnerConfigError, match="approx, explore, linucb, lspi, qlearning, rmax, search"):
        make_agent("dqn", 4, 2)
    with pytest.raises(LearnerConfigError, match="n_states"):
        QLearningAgent(0, 2)


def test_default_k_is_on_the_q_value_scale() -> None:
    # A quarter of the largest possible Q-value, reward_bound / (1 - gamma) = 50.
    assert ExplorationQAgent(2, 2, reward_bound=5.0, gamma=0.9).k == pytest.approx(12.5)
    assert ExplorationQAgent(2, 2, k=3.0).hyperparameters()["k"] == 3.0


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


# ----- shared TD update and generated documentation -------------------------------------------------


def test_td_learners_share_one_update() -> None:
    # Both TD learners inherit the update; with k = 0 the exploration function is Q itself, so fed the
    # same transitions (no act, whose RNG use differs) the two must build bit-identical tables.
    for agent_class in (QLearningAgent, ExplorationQAgent):
        assert issubclass(agent_class, TDAgent) and "_learn" not in vars(agent_class)
    world = np.random.default_rng(11)
    settings = {"seed": 0, "gamma": 0.95, "alpha_schedule": "polynomial", "initial_q": 0.3}
    agents = (QLearningAgent(6, 3, **settings), ExplorationQAgent(6, 3, k=0.0, **settings))
    masks = np.ones((6, 3), dtype=np.int8)  # the last mask shown per state, as the agents keep it
    for _ in range(2_000):
        state, next_state = (int(x) for x in world.integers(6, size=2))
        action = int(world.choice(np.flatnonzero(masks[state])))
        mask = (world.random(3) < 0.7).astype(np.int8)
        mask[world.integers(3)] = 1
        reward, terminated = float(world.normal()), bool(world.random() < 0.05)
        for agent in agents:
            agent.update(state, action, reward, next_state, mask, terminated=terminated)
        if not terminated:
            masks[next_state] = mask
    assert agents[0].q_values().tobytes() == agents[1].q_values().tobytes()
    np.testing.assert_array_equal(agents[0].visit_counts(), agents[1].visit_counts())
    with pytest.raises(TypeError):
        QLearningAgent(2, 2, lambda_=0.9)  # an unknown keyword still fails when built directly


def signature_defaults(agent_class: type[Agent]) -> dict[str, Any]:
    """Default of each keyword-only argument of the constructor, as ``inspect.signature`` shows it."""
    parameters = inspect.signature(agent_class.__init__).parameters.values()
    return {p.name: p.default for p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY}


@pytest.mark.parametrize("agent_name", sorted(AGENTS))
def test_every_hyperparameter_is_documented(agent_name: str) -> None:
    agent_class = AGENTS[agent_name]
    names = hyperparameter_names(agent_class)
    defaults = signature_defaults(agent_class)
    assert "seed" in names and names == list(defaults)
    assert all(p.kind is not p.VAR_KEYWORD for p in inspect.signature(agent_class).parameters.values())
    assert set(names) == {"seed", *agent_class(2, 2).hyperparameters()}
    docs = hyperparameter_docs(agent_class)
    assert list(docs) == names, f"undocumented: {sorted(set(names) - set(docs))}"
    for name, text in docs.items():
        assert text.endswith(".") and "Default" not in text, f"{name}: not one sentence: {text!r}"
    # The whole description states the default the signature really has.
    for name, text in hyperparameter_docs(agent_class, full=True).items():
        default = defaults[name]
        shown = f'"{default}"' if isinstance(default, str) else str(default)
        assert f"Default {shown}" in text, f"{name}: documented default differs from {shown}"
