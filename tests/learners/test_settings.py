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
    docs, full_docs = hyperparameter_docs(agent_class), hyperparameter_docs(agent_class, full=True)
    assert list(docs) == names, f"undocumented: {sorted(set(names) - set(docs))}"
    assert list(full_docs) == names, f"undocumented: {sorted(set(names) - set(full_docs))}"
    for name, text in docs.items():
        assert text.endswith(".") and "Default" not in text, f"{name}: not one sentence: {text!r}"
        assert full_docs[name].startswith(f"{text} Default"), f"{name}: the full text is not the help, then why"
    # The whole description states the default the settings really have.
    for name, text in full_docs.items():
        default = {"seed": None, **defaults}[name]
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


def test_the_td_settings_come_after_an_agents_own_and_every_field_says_its_type() -> None:
    names = learners.QLearningSettings.names()
    assert names[:4] == ["epsilon", "epsilon_schedule", "epsilon_final", "epsilon_decay_decisions"]
    assert names[4:] == learners.TDSettings.names() == ["alpha", "alpha_schedule", "omega", "gamma", "initial_q"]
    assert learners.ExploreSettings.types()["k"] == "float | None"
    assert learners.RMaxSettings.types()["known_visits"] == "int"


def test_settings_from_a_mapping_check_names_and_values_and_store_what_the_check_returns() -> None:
    settings = learners.QLearningSettings.from_mapping({"epsilon_decay_decisions": 80, "gamma": 0.5})
    assert settings.epsilon_decay_decisions == 80.0 and isinstance(settings.epsilon_decay_decisions, float)
    with pytest.raises(LearnerConfigError, match=r"unknown hyperparameter.*gama"):
        learners.QLearningSettings.from_mapping({"gama": 0.5})
    with pytest.raises(LearnerConfigError, match="epsilon_schedule must be one of"):
        learners.QLearningSettings(epsilon_schedule="cosine")
    with pytest.raises(LearnerConfigError, match="known_visits must be an integer"):
        learners.RMaxSettings(known_visits=1.5)


def test_the_help_is_one_sentence_for_a_flag_and_the_whole_text_on_request() -> None:
    short, full = learners.LSPISettings.help()["gamma"], learners.LSPISettings.help(full=True)["gamma"]
    assert short == "discount in [0, 1)." and full.startswith(short) and "Default 0.95" in full
    (gamma,) = [field for field in dataclasses.fields(learners.LSPISettings) if field.name == "gamma"]
    assert gamma.metadata["help"] == short and full == f"{short} {gamma.metadata['why']}"
