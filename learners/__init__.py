"""Learners for the crawler and any Gymnasium task with Discrete spaces (numpy only), one module per agent named as
its CLI name and class: tabular epsilon-greedy Q-learning (``qlearning``, `QLearning`), exploration-function
Q-learning (``explore``, `Explore`) and an optimistic model-based agent (``rmax``, `RMax`); over a feature matrix
the task gives, linear approximate Q-learning (``approx``, `Approx`), least-squares policy iteration (``lspi``,
`LSPI`), optimism in feature space (``linucb``, `LinUCB`) and optimism through a Gaussian process over the
physical moves (``gp``, `GP`); hill-climbing policy search over gait cycles in the move graph the task predicts
(``search``, `Search`); and the protocol's floor, an agent the task tells every pair's mean reward
(``informed``, `Informed`). Each agent's hyperparameters are one frozen dataclass,
its ``settings_class`` (e.g. `RMaxSettings`), with a default, a check, a one-sentence help and why that default
per field.

Why the defaults are what they are, with the measurements behind them: ``docs/learners.md``.

Their matrices are small, so run them with BLAS on one thread (``threadpoolctl.threadpool_limits(1, "blas")``
or ``OPENBLAS_NUM_THREADS=1``), as the crawler's training loop does: with every core busy, rmax ran 12.8x
slower at BLAS's default thread count (``crawler bench --blas``).
"""

from __future__ import annotations

from numbers import Integral

import numpy as np

from learners.approx import Approx, ApproxSettings
from learners.base import SEED_HELP, SEED_WHY, Agent, InvalidMaskError, NonFiniteRewardError
from learners.explore import Explore, ExploreSettings
from learners.feature_agent import FeatureAgent, FeatureSettings
from learners.features import check_features, onehot_features
from learners.gp import GP, GPSettings
from learners.informed import Informed, InformedSettings
from learners.linucb import LinUCB, LinUCBSettings
from learners.lspi import LSPI, LSPISettings
from learners.qlearning import QLearning, QLearningSettings
from learners.rmax import RMax, RMaxSettings
from learners.search import Search, SearchSettings
from learners.settings import JSONScalar, LearnerConfigError, Settings
from learners.td import TDAgent, TDSettings

# The CLI names, which command lines, config files, tables and checkpoints use; each is its module's name.
AGENTS: dict[str, type[Agent]] = {
    cls.name: cls for cls in (QLearning, Explore, RMax, Approx, LSPI, Search, LinUCB, GP, Informed)
}


def hyperparameter_names(agent_class: type[Agent]) -> list[str]:
    """Keyword arguments ``make_agent`` accepts for ``agent_class``: ``seed``, then its settings' fields."""
    return ["seed", *agent_class.settings_class.names()]


def hyperparameter_docs(agent_class: type[Agent], *, full: bool = False) -> dict[str, str]:
    """``{name: its one-sentence help}`` for each of ``hyperparameter_names(agent_class)`` (``full=True``: the help,
    then the default and why): ``seed`` from ``learners.base.SEED_HELP``, then the fields of its settings."""
    seed = f"{SEED_HELP} {SEED_WHY}" if full else SEED_HELP
    return {"seed": seed, **agent_class.settings_class.help(full=full)}


def make_agent(
    name: str,
    n_states: int,
    n_actions: int,
    features: np.ndarray | None = None,
    move_model: np.ndarray | None = None,
    **hyperparameters: object,
) -> Agent:
    """Build the agent registered as ``name`` in ``AGENTS`` with ``hyperparameters`` (see ``hyperparameter_names``).

    ``features`` is the (n_states, n_actions, n_features) matrix of a feature agent (``FeatureAgent``:
    approx, lspi, search, linucb); None gives them one-hot features. The tabular agents take none.

    ``reward_bound`` (explore, rmax) must come from the task: an upper bound on the reward of one
    step. Its default, 1.0, only suits tasks whose rewards are 0 or 1; on any other scale the agents
    explore too much or too little. This function knows nothing about the task, so it cannot size or
    bound the agent itself; a task package (e.g. ``crawler``) should offer a call that does.

    Raises LearnerConfigError for an unknown agent or hyperparameter name, and (from the settings) for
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
    seed = hyperparameters.pop("seed", None)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, Integral)):
        raise LearnerConfigError(f"seed must be an integer or None, got {seed!r}")
    settings = agent_class.settings_class.from_mapping(hyperparameters)
    return agent_class(
        n_states, n_actions, features, move_model, settings=settings, seed=None if seed is None else int(seed)
    )


__all__ = [
    "AGENTS",
    "GP",
    "LSPI",
    "Agent",
    "Approx",
    "ApproxSettings",
    "Explore",
    "ExploreSettings",
    "FeatureAgent",
    "FeatureSettings",
    "GPSettings",
    "Informed",
    "InformedSettings",
    "InvalidMaskError",
    "JSONScalar",
    "LSPISettings",
    "LearnerConfigError",
    "LinUCB",
    "LinUCBSettings",
    "NonFiniteRewardError",
    "QLearning",
    "QLearningSettings",
    "RMax",
    "RMaxSettings",
    "Search",
    "SearchSettings",
    "Settings",
    "TDAgent",
    "TDSettings",
    "check_features",
    "hyperparameter_docs",
    "hyperparameter_names",
    "make_agent",
    "onehot_features",
]
