"""Sweeps: a grid over agents × hyperparameters × environment settings × seeds, each cell one run of the one
loop (`cells`), on a backend (`backends`), kept in an append-only table (`table`) that a rerun resumes from.
`tuning` picks each agent's best configuration on tuning seeds and reruns it on fresh ones. `crawler compare`
is the sweep whose only axis is the agent.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import learners
from crawler.envs import EnvConfig
from crawler.errors import CrawlerError, check_names, did_you_mean
from crawler.limits import MAX_SWEEP_CELLS, MAX_SWEEP_CONFIGURATIONS
from crawler.reading import read_document
from crawler.runs import RunConfig, agent_for
from crawler.studies.backends import Backend, TaskTimes, run_tasks
from crawler.studies.cells import SeedResult, run_cell
from crawler.studies.compare import SWEPT, AgentSummary, Comparison, effective_hyperparameters
from crawler.studies.table import ResultsTable, cell_id
from crawler.studies.warm_starts import kept_checkpoints, warm_started

AGENT_AXIS = "agent"
# Environment fields a grid may vary: numbers, one value per cell (the ranges and the model file stay fixed).
ENV_AXES = tuple(
    f.name for f in dataclasses.fields(EnvConfig) if str(f.type) in ("int", "float", "str") and f.name != "robot"
)
MAX_GRID_FILE_BYTES = 1 << 20  # a sweep file names a few axes; anything larger is not one
SPEC_KEYS = ("seeds", "first_seed", "decisions", "eval_interval", "threshold")  # a TOML file's top-level keys


def hyperparameter_names(agent: str) -> set[str]:
    return set(learners.hyperparameter_names(learners.AGENTS[agent])) - {"seed"}


def _hyperparameter_types(agent: str) -> dict[str, str]:
    return learners.AGENTS[agent].settings_class.types()


_ENV_TYPES = {f.name: str(f.type) for f in dataclasses.fields(EnvConfig)}


def _typed(value: Any, annotation: str) -> Any:
    """A float-typed setting given as an integer becomes a float, so `1` and `1.0` are the same cell."""
    floats = annotation.replace(" | None", "").strip() == "float"
    return float(value) if floats and isinstance(value, int) and not isinstance(value, bool) else value


@dataclass
class SweepSpec:
    """What a sweep runs: every agent × every combination of the axes that apply to it × every seed.

    Args:
        axes: axis name → values. `agent` lists the agents; an `EnvConfig` field (`friction_scale`) applies to
            all of them; a hyperparameter (`epsilon`) to each agent that takes it; `AGENT.NAME` to that one.
        seeds: the seeds of every configuration.
        decisions: the budget of every cell.
        eval_interval: decisions between greedy evaluations.
        threshold: the fraction of the yardstick that counts as learnt.
        hyperparameters: fixed settings per agent, beneath the grid's values.
        env_config: the robot the axes change.
        training: other `RunConfig` fields every cell takes (domain randomisation: randomise_friction, …).
        warm_start: a run folder every cell starts warm from, or a study folder whose cell of the same agent and
            seed each cell starts from (`warm_starts`); None starts every cell cold.
    """

    axes: dict[str, list[Any]]
    seeds: list[int]
    decisions: int = 10_000
    eval_interval: int = 100
    threshold: float = 0.9
    hyperparameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    env_config: EnvConfig = field(default_factory=EnvConfig)
    training: dict[str, Any] = field(default_factory=dict)
    warm_start: str | None = None

    @property
    def agents(self) -> list[str]:
        return list(self.axes.get(AGENT_AXIS, []))


@dataclass(frozen=True)
class Configuration:
    """One point of the grid: an agent with its settings, run on every seed."""

    label: str  # the agent, then the settings that vary, e.g. "qlearning epsilon=0.1 friction_scale=0.5"
    agent: str
    settings: tuple[tuple[str, Any], ...]  # (axis, value) of every axis applied, in the grid's order
    hyperparameters: dict[str, Any]
    env_config: EnvConfig

    def run_config(self, spec: SweepSpec, seed: int) -> RunConfig:
        return RunConfig(
            agent=self.agent,
            decisions=spec.decisions,
            seed=seed,
            eval_interval=spec.eval_interval,
            hyperparameters=dict(self.hyperparameters),
            env_config=dataclasses.replace(self.env_config),
            **spec.training,
        )


# --- the grid ---
def parse_value(text: str) -> Any:
    """A grid value from the command line: an int or a float where it parses, else the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text.strip()


def parse_grid_flag(item: str) -> tuple[str, list[Any]]:
    """`NAME=v1,v2,…` → (NAME, [v1, v2, …])."""
    name, equals, values = item.partition("=")
    parsed = [parse_value(v) for v in values.split(",") if v.strip()]
    if not (equals and name.strip() and parsed):
        raise CrawlerError(f"--grid takes NAME=V1,V2,… (e.g. epsilon=0.05,0.1), got {item!r}")
    return name.strip(), parsed


def read_grid_file(path: Path) -> tuple[dict[str, list[Any]], dict[str, Any]]:
    """A TOML sweep file: its `[grid]` axes, and its top-level settings (seeds, decisions, …)."""
    document = read_document(Path(path), "the sweep file", MAX_GRID_FILE_BYTES, toml=True)
    grid = document.pop("grid", {})
    if not isinstance(grid, dict):
        raise CrawlerError(f"{path}: [grid] must be a table of NAME = [values]")
    strays = sorted(set(document) - set(SPEC_KEYS))
    if strays:
        raise CrawlerError(
            f"{path}: unknown key(s) {', '.join(strays)}; a sweep file takes {', '.join(SPEC_KEYS)} and [grid]"
        )
    axes = {}
    for name, values in grid.items():
        if isinstance(values, dict):  # TOML reads an unquoted a.b = … as a table
            raise CrawlerError(f'{path}: grid.{name} is a table; quote a dotted name: "{name}.NAME" = [values]')
        values = values if isinstance(values, list) else [values]
        if not values or any(isinstance(v, bool) or not isinstance(v, int | float | str) for v in values):
            raise CrawlerError(f"{path}: grid.{name} must be a number or a name, or a list of them")
        axes[name] = values
    return axes, document


def check_spec(spec: SweepSpec) -> None:
    """Names, repeats and the agents' reach of every axis, the threshold, and a budget that holds an
    evaluation; values are checked by `configurations`."""
    agents = spec.agents
    if not agents:
        raise CrawlerError("give at least one agent (in a sweep: --grid agent=qlearning,explore)")
    check_names("agent", map(str, agents), learners.AGENTS)
    if not spec.seeds or len(set(spec.seeds)) != len(spec.seeds):
        raise CrawlerError("give at least one seed, none repeated")
    strays = sorted(set(spec.hyperparameters) - set(agents))
    if strays:
        raise CrawlerError(f"hyperparameters given for agent(s) not compared: {', '.join(strays)}")
    if not (isinstance(spec.threshold, int | float) and 0 < spec.threshold <= 1):
        raise CrawlerError(f"threshold is a fraction of the optimal speed in (0, 1], got {spec.threshold!r}")
    if isinstance(spec.decisions, int) and isinstance(spec.eval_interval, int) and spec.decisions < spec.eval_interval:
        raise CrawlerError(
            f"decisions ({spec.decisions}) must be at least eval_interval ({spec.eval_interval}) to measure a gait"
        )
    for name, values in spec.axes.items():
        if len({json.dumps(v) for v in values}) != len(values):
            raise CrawlerError(f"grid axis {name} repeats a value")
        if name == AGENT_AXIS or name in ENV_AXES:
            continue
        agent, dot, parameter = name.rpartition(".")
        if dot and agent not in agents:
            raise CrawlerError(f"grid axis {name} names agent {agent!r}, which is not among the agents swept")
        takers = [a for a in ([agent] if dot else agents) if parameter in hyperparameter_names(a)]
        if not takers:
            known = sorted(set(ENV_AXES) | set().union(*(hyperparameter_names(a) for a in agents)))
            raise CrawlerError(
                f"grid axis {name!r} is no environment field nor a hyperparameter of {', '.join(agents)}"
                f"{did_you_mean(parameter, known)}; choose from {', '.join(known)}"
            )


def count_configurations(spec: SweepSpec) -> int:
    """How many configurations the grid makes, counted from its axes' lengths (nothing is expanded)."""
    return sum(
        math.prod(len(v) for n, v in spec.axes.items() if n != AGENT_AXIS and _applies(n, a)) for a in spec.agents
    )


def check_grid_size(spec: SweepSpec) -> None:
    """Refuse a grid above MAX_SWEEP_CONFIGURATIONS configurations or MAX_SWEEP_CELLS cells before any is built."""
    count = count_configurations(spec)
    cells = count * len(spec.seeds)
    if count > MAX_SWEEP_CONFIGURATIONS or cells > MAX_SWEEP_CELLS:
        raise CrawlerError(
            f"the grid makes {count:,} configurations × {len(spec.seeds):,} seeds = {cells:,} cells; a sweep takes "
            f"at most {MAX_SWEEP_CONFIGURATIONS:,} configurations and {MAX_SWEEP_CELLS:,} cells: give fewer values"
        )


def configurations(spec: SweepSpec) -> list[Configuration]:
    """Every configuration of the grid, agent by agent, each axis's values in the order given (its size checked
    first, `check_grid_size`)."""
    check_spec(spec)
    check_grid_size(spec)
    found = []
    for agent in spec.agents:
        names = [n for n in spec.axes if n != AGENT_AXIS and _applies(n, agent)]
        for values in itertools.product(*(spec.axes[n] for n in names)):
            settings = tuple(zip(names, values, strict=True))
            types = _hyperparameter_types(agent)
            fixed = spec.hyperparameters.get(agent, {})
            hyperparameters = {n: _typed(v, types.get(n, "")) for n, v in fixed.items()}
            env_fields = {}
            for name, value in settings:
                if name in ENV_AXES:
                    env_fields[name] = _typed(value, _ENV_TYPES[name])
                    continue
                parameter = name.rpartition(".")[2]
                value = _typed(value, types[parameter])
                if any(other.rpartition(".")[2] == parameter for other, _ in settings if other != name):
                    raise CrawlerError(f"two grid axes set {agent}'s {parameter}: keep one")
                hyperparameters[parameter] = value
            env_config = dataclasses.replace(spec.env_config, **env_fields)
            shown = " ".join(f"{n.rpartition('.')[2]}={shown_value(v)}" for n, v in settings if len(spec.axes[n]) > 1)
            found.append(Configuration(f"{agent} {shown}".strip(), agent, settings, hyperparameters, env_config))
    _check_distinct(found)
    return found


def _check_distinct(found: list[Configuration]) -> None:
    """Two configurations that would run the same cells (1 and 1.0 of a float), or that share a label."""
    seen: dict[str, str] = {}
    labels: set[str] = set()
    for configuration in found:
        key = json.dumps(
            [configuration.agent, configuration.hyperparameters, configuration.env_config.identity()],
            sort_keys=True,
            default=list,
        )
        if key in seen:
            raise CrawlerError(
                f"{configuration.label} and {seen[key]} are the same configuration: a grid axis repeats a value"
            )
        if configuration.label in labels:
            raise CrawlerError(
                f"two configurations are both labelled {configuration.label!r}: their values differ beyond 6 digits"
            )
        seen[key] = configuration.label
        labels.add(configuration.label)


def _applies(name: str, agent: str) -> bool:
    if name in ENV_AXES:
        return True
    owner, dot, parameter = name.rpartition(".")
    return (not dot or owner == agent) and parameter in hyperparameter_names(agent)


def shown_value(value: object) -> str:
    """A setting's value as labels and headers show it: floats in their shortest form (`0.9`, `1e-05`)."""
    return f"{value:g}" if isinstance(value, float) else str(value)


def check_configurations(found: Sequence[Configuration], spec: SweepSpec) -> None:
    """Check each configuration and build its agent once, so a bad value fails before any worker starts.

    One robot, and each feature matrix, is built once per distinct environment (a robot takes about 10 ms, an
    agent much less), so the checks of a 2,000-configuration grid on one robot take seconds, not minutes.
    """
    by_robot: dict[str, list[tuple[Configuration, RunConfig]]] = {}
    for configuration in found:
        config = configuration.run_config(spec, spec.seeds[0])
        by_robot.setdefault(_robot_key(config.env_config), []).append((configuration, config))
    for members in by_robot.values():
        env = None
        feature_cache: dict[str, np.ndarray] = {}
        try:
            for configuration, config in members:
                try:
                    config.check()
                    env = env or config.env_config.make()
                    agent_for(env, config.agent, config.seed, feature_cache=feature_cache, **config.hyperparameters)
                except CrawlerError as exc:
                    raise CrawlerError(f"{configuration.label}: {exc}") from None
        finally:
            if env is not None:
                env.close()


# --- running ---
@dataclass
class SweepResult:
    """Every cell's result in grid order (configuration, then seed), and how many came from the table."""

    spec: SweepSpec
    configurations: list[Configuration]
    results: list[SeedResult]
    resumed: int  # cells found finished in the table, not run again

    def comparison(self, configurations: Sequence[Configuration] | None = None) -> Comparison:
        """The per-configuration summary of `configurations` (default all), for the reports."""
        chosen = list(configurations or self.configurations)
        labels = {c.label for c in chosen}
        results = [r for r in self.results if r.label in labels]
        summaries = [
            AgentSummary.of(c.label, [r for r in results if r.label == c.label], self.spec.threshold) for c in chosen
        ]
        yardsticks = {r.yardstick for r in results}
        agents = list(dict.fromkeys(c.agent for c in chosen))
        if len(chosen) == len(agents):  # one configuration per agent: show each one's settings in full
            hyperparameters = {c.label: effective_hyperparameters(c.run_config(self.spec, 0)) for c in chosen}
        else:  # the grid's values differ per configuration (and are in the labels): the fixed ones, and the swept
            hyperparameters = {a: dict(self.spec.hyperparameters.get(a, {})) for a in agents}
            for c in chosen:
                for name, _ in c.settings:
                    if len(self.spec.axes[name]) > 1:
                        hyperparameters[c.agent][name.rpartition(".")[2]] = SWEPT
        return Comparison(
            results=results,
            summaries=summaries,
            yardstick=yardsticks.pop() if len(yardsticks) == 1 else math.nan,
            threshold=self.spec.threshold,
            env_config=self.spec.env_config,
            hyperparameters=hyperparameters,
        )


YardstickOf = Callable[[EnvConfig], float]


def run_sweep(
    spec: SweepSpec,
    table: ResultsTable,
    backend: Backend,
    yardstick_of: YardstickOf,
    found: Sequence[Configuration] | None = None,
    on_result: Callable[[SeedResult], None] | None = None,
    on_retry: Callable[[int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_times: Callable[[int, TaskTimes], None] | None = None,
) -> SweepResult:
    """Run every cell of `found` (default: the grid's configurations, checked here; a caller that gives
    `found` has checked it with `check_configurations`) × `spec.seeds` not in `table` yet.

    Each finished cell is appended to `table` here, in the parent, as it arrives; a stop or a failure leaves
    every finished cell in the table, so the same call goes on where it stopped. `yardstick_of(env_config)` gives
    each robot's optimal speed (the oracle), asked once per distinct robot. `on_start(to_run, in_table)` is
    called once the cells still to run are known; `on_times(i, times)` after the i-th of those cells is kept.
    """
    if found is None:
        found = configurations(spec)
        check_configurations(found, spec)
    found = list(found)
    cells = [(c, c.run_config(spec, seed)) for c in found for seed in spec.seeds]
    if spec.warm_start is not None:
        started = warm_started([config for _, config in cells], Path(spec.warm_start))
        cells = [(c, config) for (c, _), config in zip(cells, started, strict=True)]
    yardsticks: dict[str, float] = {}
    for _, config in cells:
        if _robot_key(config.env_config) not in yardsticks:
            speed = yardstick_of(config.env_config)
            if not (isinstance(speed, int | float) and math.isfinite(speed) and speed > 0):
                raise CrawlerError(f"the yardstick (optimal speed) must be a positive speed, got {speed!r}")
            yardsticks[_robot_key(config.env_config)] = speed
    cell_yardsticks = [yardsticks[_robot_key(config.env_config)] for _, config in cells]
    ids = [cell_id(config, spec.threshold, y) for (_, config), y in zip(cells, cell_yardsticks, strict=True)]
    waiting = [i for i, key in enumerate(ids) if key not in table.results]
    if on_start is not None:
        on_start(len(waiting), len(cells) - len(waiting))

    def keep(position: int, result: SeedResult) -> None:
        result.label = cells[waiting[position]][0].label
        table.append(result, spec.threshold)
        if on_result is not None:
            on_result(result)

    kept = kept_checkpoints(table, [ids[i] for i in waiting])
    arguments = [(cells[i][1], cell_yardsticks[i], spec.threshold, path) for i, path in zip(waiting, kept, strict=True)]
    run_tasks(run_cell, arguments, backend, keep, on_retry, on_times)
    results = [table.results[key] for key in ids]
    for (configuration, _), result in zip(cells, results, strict=True):
        result.label = configuration.label  # a table row keeps the label of the sweep that ran it
    return SweepResult(spec, found, results, resumed=len(cells) - len(waiting))


def _robot_key(env_config: EnvConfig) -> str:
    return json.dumps(env_config.identity(), sort_keys=True, default=list)
