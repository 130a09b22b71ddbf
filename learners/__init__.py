"""Learners for the crawler and any Gymnasium task with Discrete spaces (numpy only): tabular epsilon-greedy
Q-learning, exploration-function Q-learning and an optimistic model-based agent; linear approximate
Q-learning, least-squares policy iteration and linucb (optimism in feature space) over a feature matrix the task
gives; hill-climbing policy search over gait cycles in the move graph the task predicts.

Why the defaults are what they are, with the measurements behind them: ``docs/learners.md``.

Their matrices are small, so run them with BLAS on one thread (``threadpoolctl.threadpool_limits(1, "blas")``
or ``OPENBLAS_NUM_THREADS=1``), as the crawler's training loop does: with every core busy, rmax ran 12.8x
slower at BLAS's default thread count (``crawler bench --blas``).
"""

from __future__ import annotations

import inspect
import re
from typing import Any

import numpy as np

from learners.base import Agent, InvalidMaskError, LearnerConfigError, NonFiniteRewardError
from learners.exploration import ExplorationQAgent
from learners.feature_optimism import FeatureOptimismAgent
from learners.features import check_features, onehot_features
from learners.linear import ApproxQAgent, FeatureAgent
from learners.lspi import LSPIAgent
from learners.model_based import OptimisticModelAgent
from learners.policy_search import PolicySearchAgent
from learners.qlearning import QLearningAgent
from learners.td import TDAgent

AGENTS: dict[str, type[Agent]] = {
    cls.name: cls
    for cls in (
        QLearningAgent,
        ExplorationQAgent,
        OptimisticModelAgent,
        ApproxQAgent,
        LSPIAgent,
        PolicySearchAgent,
        FeatureOptimismAgent,
    )
}


def hyperparameter_names(agent_class: type[Agent]) -> list[str]:
    """Keyword arguments ``make_agent`` accepts for ``agent_class`` (``seed`` included).

    They are the keyword-only arguments of its constructor's signature; for the TD learners that
    signature includes the TD settings they pass on to ``TDAgent`` (see ``TDAgent``).
    """
    parameters = inspect.signature(agent_class.__init__).parameters.values()
    return [p.name for p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY]


def make_agent(
    name: str,
    n_states: int,
    n_actions: int,
    features: np.ndarray | None = None,
    move_model: np.ndarray | None = None,
    **hyperparameters: Any,
) -> Agent:
    """Build the agent registered as ``name`` in ``AGENTS`` with ``hyperparameters`` (see ``hyperparameter_names``).

    ``features`` is the (n_states, n_actions, n_features) matrix of a feature agent (``FeatureAgent``:
    approx, lspi, search); None gives them one-hot features. The tabular agents take none.

    ``reward_bound`` (explore, rmax) must come from the task: an upper bound on the reward of one
    step. Its default, 1.0, only suits tasks whose rewards are 0 or 1; on any other scale the agents
    explore too much or too little. This function knows nothing about the task, so it cannot size or
    bound the agent itself; a task package (e.g. ``crawler``) should offer a call that does.

    Raises LearnerConfigError for an unknown agent or hyperparameter name, and (from the agent) for
    a value out of range.
    """
    if name not in AGENTS:
        raise LearnerConfigError(f"unknown agent {name!r}; choose one of {', '.join(sorted(AGENTS))}")
    agent_class = AGENTS[name]
    valid = hyperparameter_names(agent_class)
    unknown = sorted(set(hyperparameters) - set(valid))
    if unknown:
        raise LearnerConfigError(
            f"unknown hyperparameter(s) {', '.join(unknown)} for agent {name!r}; valid: {', '.join(valid)}"
        )
    if move_model is not None and not agent_class.uses_move_model:
        raise LearnerConfigError(f"agent {name!r} takes no move model")
    if agent_class.uses_move_model:
        return agent_class(n_states, n_actions, features, move_model, **hyperparameters)
    if issubclass(agent_class, FeatureAgent):
        return agent_class(n_states, n_actions, features, **hyperparameters)
    if features is not None:
        raise LearnerConfigError(f"agent {name!r} is tabular and takes no feature matrix")
    return agent_class(n_states, n_actions, **hyperparameters)


_ENTRY = re.compile(r"(\w+): (.*)")
_SENTENCE_END = re.compile(r"(?<=\.)\s+(?=[A-Z])")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _arguments_section(docstring: str | None) -> dict[str, str]:
    """``{name: description}`` from the first "Arguments" section of ``docstring``.

    The section starts at a line beginning with "Arguments" and ending (maybe a few lines on) in ":".
    Entries are lines ``name: text`` one level deeper than the header; lines indented deeper still
    continue the entry above. A blank line or a line back at the header's level ends the section.
    """
    lines = inspect.cleandoc(docstring or "").splitlines()
    starts = [i for i, line in enumerate(lines) if line.strip().startswith("Arguments")]
    if not starts:
        return {}
    header_indent = _indent(lines[starts[0]])
    end = starts[0]  # the header may wrap; it ends with the first line ending in ":"
    while end < len(lines) and not lines[end].rstrip().endswith(":"):
        end += 1
    entries: dict[str, list[str]] = {}
    entry_indent = None
    for line in lines[end + 1 :]:
        indent = _indent(line)
        if not line.strip() or indent <= header_indent:
            break
        if entry_indent is None:
            entry_indent = indent
        match = _ENTRY.fullmatch(line.strip()) if indent == entry_indent else None
        if match:
            entries[match[1]] = [match[2]]
        elif indent > entry_indent and entries:
            entries[next(reversed(entries))].append(line.strip())
        else:
            break
    return {name: " ".join(parts) for name, parts in entries.items()}


def hyperparameter_docs(agent_class: type[Agent], *, full: bool = False) -> dict[str, str]:
    """``{name: first sentence of its description}`` for each of ``hyperparameter_names(agent_class)``.

    The descriptions are read from the "Arguments" sections of the docstrings of ``agent_class`` and
    its bases, the most derived first (``seed`` is documented on ``Agent``, the TD settings on
    ``TDAgent``). ``full=True`` gives whole descriptions (default and why). A name no docstring
    describes is left out; the tests check that none is.
    """
    described: dict[str, str] = {}
    for klass in reversed(agent_class.__mro__):
        described.update(_arguments_section(vars(klass).get("__doc__")))
    return {
        name: described[name] if full else _SENTENCE_END.split(described[name], maxsplit=1)[0]
        for name in hyperparameter_names(agent_class)
        if name in described
    }


__all__ = [
    "AGENTS",
    "Agent",
    "ApproxQAgent",
    "ExplorationQAgent",
    "FeatureAgent",
    "FeatureOptimismAgent",
    "InvalidMaskError",
    "LSPIAgent",
    "LearnerConfigError",
    "NonFiniteRewardError",
    "OptimisticModelAgent",
    "PolicySearchAgent",
    "QLearningAgent",
    "TDAgent",
    "check_features",
    "hyperparameter_docs",
    "hyperparameter_names",
    "make_agent",
    "onehot_features",
]
