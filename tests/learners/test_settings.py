"""Hyperparameters as data (`learners/settings.py`): every field documented with its default, frozen, checked and
resolved.
"""

from __future__ import annotations

import dataclasses

import pytest

import learners
from learners import (
    AGENTS,
    Explore,
    LearnerConfigError,
    hyperparameter_docs,
    hyperparameter_names,
)


@pytest.mark.parametrize("agent_name", sorted(AGENTS))
def test_every_hyperparameter_is_documented(agent_name: str) -> None:
    agent_class = AGENTS[agent_name]
    names = hyperparameter_names(agent_class)
    defaults = agent_class.settings_class.defaults()
    assert names == ["seed", *defaults]
    assert set(names) == {"seed", *agent_class(2, 2).hyperparameters()}
    docs = hyperparameter_docs(agent_class)
    assert list(docs) == names[1:], f"undocumented: {sorted(set(names[1:]) - set(docs))}"
    for name, text in docs.items():
        assert text.endswith(".") and "Default" not in text, f"{name}: not one sentence: {text!r}"
    # The whole description states the default the settings really have.
    for name, text in hyperparameter_docs(agent_class, full=True).items():
        default = defaults[name]
        shown = f'"{default}"' if isinstance(default, str) else str(default)
        assert f"Default {shown}" in text, f"{name}: documented default differs from {shown}"


def test_settings_are_frozen_checked_and_resolved() -> None:
    settings = learners.ExploreSettings(reward_bound=2.0, gamma=0.5)
    assert settings.k == pytest.approx(1.0) and settings.as_dict()["k"] == pytest.approx(1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.gamma = 0.1  # type: ignore[misc] # frozen: what the test checks
    with pytest.raises(LearnerConfigError, match="gamma"):
        learners.ExploreSettings(gamma=1.0)
    agent = Explore(3, 2, settings=settings, seed=0)
    assert agent.settings is settings and agent.hyperparameters() == settings.as_dict()
    with pytest.raises(LearnerConfigError, match="not both"):
        Explore(3, 2, settings=settings, gamma=0.5)
    with pytest.raises(LearnerConfigError, match="takes ExploreSettings"):
        Explore(3, 2, settings=learners.QLearningSettings())
