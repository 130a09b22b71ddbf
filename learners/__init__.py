"""Tabular learners for the crawler and any Gymnasium task with Discrete spaces (numpy only):
epsilon-greedy Q-learning, exploration-function Q-learning and an optimistic model-based agent.
"""

from __future__ import annotations

import inspect
from typing import Any

from learners.base import Agent, InvalidMaskError, LearnerConfigError, NonFiniteRewardError
from learners.exploration import ExplorationQAgent
from learners.model_based import OptimisticModelAgent
from learners.qlearning import QLearningAgent

AGENTS: dict[str, type[Agent]] = {cls.name: cls for cls in (QLearningAgent, ExplorationQAgent, OptimisticModelAgent)}


def hyperparameter_names(agent_class: type[Agent]) -> list[str]:
    """Keyword arguments ``make_agent`` accepts for ``agent_class`` (``seed`` included)."""
    parameters = inspect.signature(agent_class.__init__).parameters.values()
    return [p.name for p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY]


def make_agent(name: str, n_states: int, n_actions: int, **hyperparameters: Any) -> Agent:
    """Build the agent registered as ``name``; unknown names or hyperparameters raise LearnerConfigError."""
    if name not in AGENTS:
        raise LearnerConfigError(f"unknown agent {name!r}; choose one of {', '.join(sorted(AGENTS))}")
    agent_class = AGENTS[name]
    valid = hyperparameter_names(agent_class)
    unknown = sorted(set(hyperparameters) - set(valid))
    if unknown:
        raise LearnerConfigError(
            f"unknown hyperparameter(s) {', '.join(unknown)} for agent {name!r}; valid: {', '.join(valid)}"
        )
    return agent_class(n_states, n_actions, **hyperparameters)


__all__ = [
    "AGENTS",
    "Agent",
    "ExplorationQAgent",
    "InvalidMaskError",
    "LearnerConfigError",
    "NonFiniteRewardError",
    "OptimisticModelAgent",
    "QLearningAgent",
    "hyperparameter_names",
    "make_agent",
]
