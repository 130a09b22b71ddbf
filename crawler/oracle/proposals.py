"""Candidate gaits proposed from the walk's models: the averaged model's k best cycles, the loops of its
discounted greedy policies, the history model's cycles and loops, and the in-gait model's refits.
Each proposal goes to the `GaitJudge`, which executes it; `solve_oracle` decides the order.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from crawler.envs import ACTION_NAMES
from crawler.envs.gaits import Gait
from crawler.oracle.model import DeterministicModel
from crawler.oracle.search import Candidate, GaitJudge
from crawler.oracle.solvers import best_cycles, discounted_policy, follow_policy, max_mean_cycle


def propose_model_cycles(judge: GaitJudge, model: DeterministicModel, count: int) -> list[Candidate]:
    """The `count` best cycles of the averaged model, best first (the first is Karp's optimum)."""
    weights, edge_action = model.edge_weights()
    proposed = []
    # The k-best search revisits overlapping subgraphs; a few expansions per cycle bound its time.
    for mean, cycle in best_cycles(weights, count, 4 * count):
        actions = tuple(int(edge_action[u, v]) for u, v in itertools.pairwise(cycle))
        candidate = judge.propose(Gait(judge.env.buckets(cycle[0]), actions), "model cycle", mean)
        if candidate is not None:
            proposed.append(candidate)
    return proposed


def propose_policy_loops(judge: GaitJudge, model: DeterministicModel, policy: np.ndarray, method: str) -> None:
    """The loops `policy` settles into in the model, from every state that has a known action."""
    loops = {
        tuple(follow_policy(model, policy, state)[1])
        for state in range(model.n_states)
        if np.isfinite(model.reward[state]).any()
    }
    for loop in loops:
        actions = tuple(int(policy[s]) for s in loop)
        mean = float(np.mean([model.reward[s, a] for s, a in zip(loop, actions, strict=True)]))
        judge.propose(Gait(judge.env.buckets(loop[0]), actions), method, mean)


def discounted_table(
    judge: GaitJudge, model: DeterministicModel, policies: dict[float, np.ndarray]
) -> dict[str, dict[str, Any]]:
    """Each discount's greedy policy as a learner would run it: the loop it settles into from the middle
    state, measured like every candidate (it is one)."""
    env = judge.env
    middle = env.state_index(*env.middle_buckets)
    table: dict[str, dict[str, Any]] = {}
    for gamma, policy in policies.items():
        _, loop = follow_policy(model, policy, middle)
        actions = [int(policy[s]) for s in loop]
        candidate = judge.propose(Gait(env.buckets(loop[0]), tuple(actions)), f"discounted γ={gamma!r}")
        # A loop of the model is always a closed simple cycle, unless the policy stands on an illegal move.
        executed = judge.steady(candidate) if candidate is not None else 0.0
        table[repr(gamma)] = {
            "model_speed": float(np.mean([model.reward[s, a] for s, a in zip(loop, actions, strict=True)])),
            "executed_speed": float(executed),
            "fraction_of_yardstick": float("nan"),  # filled in once the yardstick is known
            "cycle_buckets": [list(env.buckets(s)) for s in loop],
            "cycle_moves": [ACTION_NAMES[a] for a in actions],
        }
    return table


def propose_history_gaits(
    judge: GaitJudge, history: DeterministicModel, cycles: int, gammas: tuple[float, ...]
) -> None:
    """The history model's `cycles` best cycles and the loops its discounted greedy policies settle into from
    every state; a loop that visits a bucket state twice (entered by two moves) is not a gait and is dropped."""
    n_states = judge.env.n_states

    def propose(states: list[int], actions: list[int], mean: float) -> None:
        judge.propose(Gait(judge.env.buckets(states[0] % n_states), tuple(actions)), "history model", mean)

    weights, edge_action = history.edge_weights()
    # Karp on 4 x the states is the oracle's most expensive solve: few expansions per cycle bound it.
    for mean, cycle in best_cycles(weights, cycles, 3 * cycles):
        propose(cycle[:-1], [int(edge_action[u, v]) for u, v in itertools.pairwise(cycle)], mean)
    for gamma in gammas:
        policy = discounted_policy(history, gamma)
        loops = {tuple(follow_policy(history, policy, state)[1]) for state in range(history.n_states)}
        for loop in loops:
            actions = [int(policy[s]) for s in loop]
            propose(
                list(loop), actions, float(np.mean([history.reward[s, a] for s, a in zip(loop, actions, strict=True)]))
            )


def propose_refits(judge: GaitJudge, model: DeterministicModel, rounds: int) -> None:
    """The "in-gait model" method: price every pair by what it earned inside the gaits executed so far (the
    walk's mean where no gait took it), solve that model again, execute its best cycle, and repeat while it
    proposes a gait not yet executed. Each round corrects the prices the last gait exposed."""
    env = judge.env
    for _ in range(rounds):
        refit = DeterministicModel(judge.in_gait_rewards(model.reward), model.next_state)
        weights, edge_action = refit.edge_weights()
        try:
            mean, cycle = max_mean_cycle(weights)
        except ValueError:
            return
        actions = tuple(int(edge_action[u, v]) for u, v in itertools.pairwise(cycle))
        candidate = judge.propose(Gait(env.buckets(cycle[0]), actions), "in-gait model", mean)
        if candidate is None or candidate.screen is not None:
            return
        judge.screen(candidate)
