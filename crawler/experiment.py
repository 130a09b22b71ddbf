"""The one training loop: an agent on the crawler as a continuing task, with greedy evaluation and metrics.

`TrainingRun` is used by `crawler train`, `crawler compare` and the tests; they differ only in
what they do with its history. Its state (agent, environment, history) round-trips through `checkpoint`
files so that a resumed run is bit-identical to one that was never interrupted.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

import learners
from crawler.atomic import write_atomically
from crawler.env import CrawlerEnv
from crawler.errors import CrawlerError

CHECKPOINT_FORMAT = 1


@dataclass
class EnvConfig:
    """The environment settings a run uses (a subset of `CrawlerEnv`'s arguments, JSON-able)."""

    xml_file: str | None = field(default=None, metadata={"help": "MJCF model file (default: the packaged crawler)"})
    arm_buckets: int = field(default=9, metadata={"help": "number of arm angle buckets"})
    hand_buckets: int = field(default=13, metadata={"help": "number of hand angle buckets"})
    control_period: float = field(default=0.3, metadata={"help": "minimum simulated seconds per decision"})
    friction_scale: float = field(default=1.0, metadata={"help": "multiplies all friction coefficients"})
    mass_scale: float = field(default=1.0, metadata={"help": "multiplies all masses"})

    def make(self, **extra: Any) -> CrawlerEnv:
        return CrawlerEnv(**dataclasses.asdict(self), **extra)


@dataclass
class RunConfig:
    """Everything that defines a training run; it feeds the CLI, config.json and the experiment tables."""

    agent: str = field(default="rmax", metadata={"help": f"learner: one of {', '.join(learners.AGENTS)}"})
    decisions: int = field(default=2000, metadata={"help": "decisions to train for (total, when resuming)"})
    seed: int = field(default=0, metadata={"help": "seed of the agent's random generator"})
    eval_interval: int = field(default=100, metadata={"help": "evaluate the greedy policy every N decisions"})
    eval_decisions: int = field(default=56, metadata={"help": "decisions measured per evaluation"})
    eval_warmup: int = field(default=14, metadata={"help": "greedy decisions run before measuring"})
    hyperparameters: dict[str, Any] = field(default_factory=dict, metadata={"help": "agent hyperparameters"})
    env: EnvConfig = field(default_factory=EnvConfig)

    def validate(self) -> None:
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise CrawlerError(f"seed must be a non-negative integer, got {self.seed!r}")
        for name in ("decisions", "eval_interval", "eval_decisions"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise CrawlerError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.eval_warmup, int) or self.eval_warmup < 0:
            raise CrawlerError(f"eval_warmup must be a non-negative integer, got {self.eval_warmup!r}")
        if self.agent not in learners.AGENTS:
            raise CrawlerError(f"unknown agent {self.agent!r}; choose one of {', '.join(learners.AGENTS)}")

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunConfig:
        try:
            env = EnvConfig(**data.get("env", {}))
            fields = {f.name for f in dataclasses.fields(cls)} - {"env"}
            return cls(**{k: v for k, v in data.items() if k in fields}, env=env)
        except TypeError as exc:
            raise CrawlerError(f"config does not describe a training run: {exc}") from None


@dataclass
class EvaluationRow:
    """One line of metrics.csv: the state of learning at an evaluation point."""

    decision: int
    greedy_speed: float  # metres per decision
    exploration: float
    mean_reward: float  # over the last eval interval, metres per decision
    cumulative_reward: float
    cumulative_regret: float  # NaN when the optimal speed is unknown
    divergences: int


METRIC_COLUMNS = [f.name for f in dataclasses.fields(EvaluationRow)]


def software_versions() -> dict[str, str]:
    """Versions that matter for repeating a run."""
    import gymnasium
    import mujoco

    import crawler

    return {
        "crawler": crawler.__version__,
        "mujoco": mujoco.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


class TrainingRun:
    """An agent learning on the crawler, one decision at a time, with periodic greedy evaluation.

    Args:
        config: what to run (validated here).
        optimal_speed: the yardstick v* (metres per decision) for regret, or None if not known.
    """

    def __init__(self, config: RunConfig, optimal_speed: float | None = None) -> None:
        config.validate()
        self.config = config
        self.optimal_speed = optimal_speed
        self.env = config.env.make()
        self.eval_env = config.env.make()
        self.agent = make_agent_for(config.agent, self.env, config.seed, config.hyperparameters)
        self.decision = 0
        self.state, info = self.env.reset(seed=config.seed)
        self.mask = info["action_mask"]
        self.rewards = np.zeros(config.decisions)
        self.qpos = np.zeros((config.decisions, self.env.physics.model.nq))
        self.evaluations: list[EvaluationRow] = []
        self.greedy_policy: np.ndarray | None = None  # the policy of the last evaluation
        # The last evaluation's rollout: (visited states, actions taken there, speed). The physics is
        # deterministic, so a policy that agrees on those states repeats the rollout exactly.
        self._last_rollout: tuple[np.ndarray, np.ndarray, float] | None = None

    # --- the loop ---
    def run(
        self,
        until: int | None = None,
        should_stop: Callable[[], bool] = lambda: False,
        on_evaluation: Callable[[EvaluationRow], None] | None = None,
        on_checkpoint: Callable[[], None] | None = None,
        checkpoint_interval: int = 0,
    ) -> bool:
        """Train up to decision `until` (default: the config's total). False if `should_stop()` cut it short.

        `should_stop` is checked between decisions, so a stop always leaves a consistent state.
        `on_checkpoint` is called after every `checkpoint_interval`-th decision (0: never).
        """
        until = self.config.decisions if until is None else until
        self._grow(until)
        # The learners' linear algebra is tiny: BLAS threads only contend (measured 10x slower under load).
        with threadpool_limits(limits=1, user_api="blas"):
            return self._run(until, should_stop, on_evaluation, on_checkpoint, checkpoint_interval)

    def _run(
        self,
        until: int,
        should_stop: Callable[[], bool],
        on_evaluation: Callable[[EvaluationRow], None] | None,
        on_checkpoint: Callable[[], None] | None,
        checkpoint_interval: int,
    ) -> bool:
        env, agent, interval = self.env, self.agent, self.config.eval_interval
        state, mask = self.state, self.mask
        qpos, rewards = self.env.physics.data.qpos, self.rewards
        try:
            while self.decision < until:
                action = agent.act(state, mask)
                next_state, reward, _, _, info = env.step(action)
                mask = info["action_mask"]
                if not info["diverged"]:  # a restored state says nothing about what the action does
                    agent.update(state, action, reward, next_state, mask)
                rewards[self.decision] = reward
                self.qpos[self.decision] = qpos
                state = next_state
                self.decision += 1
                if self.decision % interval == 0:
                    self.state, self.mask = state, mask
                    row = self.evaluate()
                    if on_evaluation is not None:
                        on_evaluation(row)
                if on_checkpoint is not None and checkpoint_interval and self.decision % checkpoint_interval == 0:
                    self.state, self.mask = state, mask
                    on_checkpoint()
                if should_stop():
                    break
        finally:
            self.state, self.mask = state, mask
        return self.decision >= until

    def _grow(self, until: int) -> None:
        if until > len(self.rewards):
            extra = until - len(self.rewards)
            self.rewards = np.concatenate([self.rewards, np.zeros(extra)])
            self.qpos = np.concatenate([self.qpos, np.zeros((extra, self.qpos.shape[1]))])

    def greedy_speed(self) -> float:
        """Speed (metres per decision) of the current greedy policy, measured on the evaluation env."""
        policy = self.agent.greedy_policy(self.env.action_masks)
        self.greedy_policy = policy
        if self._last_rollout is not None:
            visited, actions, speed = self._last_rollout
            if np.array_equal(policy[visited], actions):
                return speed
        speed, visited = policy_speed(self.eval_env, policy, self.config.eval_warmup, self.config.eval_decisions)
        self._last_rollout = (visited, policy[visited], speed)
        return speed

    def evaluate(self) -> EvaluationRow:
        t = self.decision
        window = self.rewards[max(0, t - self.config.eval_interval) : t]
        cumulative = float(self.rewards[:t].sum())
        regret = t * self.optimal_speed - cumulative if self.optimal_speed is not None else float("nan")
        row = EvaluationRow(
            decision=t,
            greedy_speed=self.greedy_speed(),
            exploration=float(self.agent.exploration_level()),
            mean_reward=float(window.mean()) if len(window) else 0.0,
            cumulative_reward=cumulative,
            cumulative_regret=float(regret),
            divergences=self.env.divergences,
        )
        self.evaluations.append(row)
        return row

    # --- checkpoints ---
    def checkpoint_arrays(self) -> dict[str, np.ndarray]:
        """The run's whole state as numpy arrays (JSON parts as 0-d unicode arrays); no pickle needed."""
        agent_state = self.agent.state_dict()
        meta = {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_json(),
            "decision": self.decision,
            "optimal_speed": self.optimal_speed,
            "agent": {k: v for k, v in agent_state.items() if k != "arrays"},
        }
        arrays: dict[str, np.ndarray] = {"meta": np.array(json.dumps(meta))}
        arrays.update({f"agent.{k}": v for k, v in agent_state["arrays"].items()})
        arrays.update({f"env.{k}": v for k, v in self.env.get_state().items()})
        arrays["history.rewards"] = self.rewards[: self.decision]
        arrays["history.qpos"] = self.qpos[: self.decision]
        arrays["history.evaluations"] = np.array(
            [dataclasses.astuple(row) for row in self.evaluations], dtype=np.float64
        ).reshape(-1, len(METRIC_COLUMNS))
        return arrays

    def save_checkpoint(self, path: Path) -> None:
        """Write the checkpoint atomically: a temporary file in the same folder, then a rename."""
        write_atomically(path, lambda f: np.savez(f, **self.checkpoint_arrays()))

    @classmethod
    def from_checkpoint(cls, path: Path, config: RunConfig | None = None) -> TrainingRun:
        """Rebuild a run from `save_checkpoint`'s file; `config` may raise the decision total."""
        arrays, meta = read_checkpoint(path)
        saved = RunConfig.from_json(meta["config"])
        if config is None:
            config = saved
        elif _identity(config) != _identity(saved):
            raise CrawlerError(f"checkpoint {path} was made by a different run configuration: {_identity(saved)}")
        run = cls(config, optimal_speed=meta.get("optimal_speed"))
        try:
            run._restore(path, arrays, meta)
        except BaseException:
            run.close()
            raise
        return run

    def _restore(self, path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
        agent_state = dict(meta["agent"])
        agent_state["arrays"] = {k[6:]: v for k, v in arrays.items() if k.startswith("agent.")}
        try:
            self.agent.load_state_dict(agent_state)
        except learners.LearnerConfigError as exc:
            raise CrawlerError(f"checkpoint {path} does not fit this agent: {exc}") from None
        self.env.set_state({k[4:]: v for k, v in arrays.items() if k.startswith("env.")})
        self.decision = int(meta["decision"])
        try:
            rewards, qpos = arrays["history.rewards"], arrays["history.qpos"]
            evaluations = arrays["history.evaluations"]
        except KeyError as exc:
            raise CrawlerError(f"checkpoint {path} lacks its history ({exc})") from None
        if len(rewards) != self.decision or qpos.shape != (self.decision, self.qpos.shape[1]):
            raise CrawlerError(f"checkpoint {path} history does not match its decision count")
        self._grow(max(self.config.decisions, self.decision))
        self.rewards[: self.decision] = rewards
        self.qpos[: self.decision] = qpos
        self.evaluations = [_row(values) for values in evaluations]
        self.state = self.env.state_index(self.env.arm_bucket, self.env.hand_bucket)
        self.mask = self.env.action_mask()

    def metrics_csv(self) -> str:
        lines = [",".join(METRIC_COLUMNS)]
        lines += [",".join(repr(v) for v in dataclasses.astuple(row)) for row in self.evaluations]
        return "\n".join(lines) + "\n"

    def close(self) -> None:
        self.env.close()
        self.eval_env.close()


def make_agent_for(agent: str, env: CrawlerEnv, seed: int | None, hyperparameters: dict[str, Any]) -> learners.Agent:
    """The learner `agent` sized for `env`; its optimism bound defaults to what one bucket move can carry the body."""
    hyper = dict(hyperparameters)
    if agent not in learners.AGENTS:
        raise CrawlerError(f"unknown agent {agent!r}; choose one of {', '.join(learners.AGENTS)}")
    if "reward_bound" in learners.hyperparameter_names(learners.AGENTS[agent]) and "reward_bound" not in hyper:
        hyper["reward_bound"] = env.max_step_reward
    try:
        return learners.make_agent(agent, env.n_states, 4, seed=seed, **hyper)
    except learners.LearnerConfigError as exc:
        raise CrawlerError(str(exc)) from None


def _identity(config: RunConfig) -> dict[str, Any]:
    """The parts of a config a resumed run must share with the checkpoint (everything but the total)."""
    data = config.to_json()
    data.pop("decisions")
    return data


def _row(values: np.ndarray) -> EvaluationRow:
    kinds = [f.type for f in dataclasses.fields(EvaluationRow)]
    return EvaluationRow(*(int(v) if kind == "int" else float(v) for v, kind in zip(values, kinds, strict=True)))


def policy_speed(env: CrawlerEnv, policy: np.ndarray, warmup: int, decisions: int) -> tuple[float, np.ndarray]:
    """Mean reward per decision of a fixed state -> action policy from the settled middle state.

    Returns the speed and the states the rollout acted in.
    """
    state, _ = env.reset()
    visited = []
    for _ in range(warmup):
        visited.append(state)
        state = env.step(int(policy[state]))[0]
    total = 0.0
    for _ in range(decisions):
        visited.append(state)
        state, reward, _, _, _ = env.step(int(policy[state]))
        total += reward
    return total / decisions, np.unique(visited)


def read_checkpoint(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load a checkpoint's arrays (no pickle) and its JSON metadata; a bad file is a `CrawlerError`."""
    if not path.is_file():
        raise CrawlerError(f"no checkpoint at {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
        meta = json.loads(str(arrays.pop("meta")))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise CrawlerError(f"checkpoint {path} is corrupt or not a crawler checkpoint ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CrawlerError(f"checkpoint {path} has an unknown format; it was not written by this crawler")
    return arrays, meta
