"""The one way to run a fixed behaviour on a crawler env and measure it: a policy (state -> action) or a gait
(a cycle of actions), from a settled start, with warm-up decisions that are not measured.

Used by the training loop's greedy evaluation, the oracle, the hand-written gaits and replay.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crawler.stopping import raise_if_stopped


@dataclass(frozen=True)
class Rollout:
    """What a rollout measured: the rewards after the warm-up (metres) and every state acted in."""

    rewards: np.ndarray
    states: np.ndarray

    @property
    def speed(self) -> float:
        """Mean reward per measured decision (metres per decision)."""
        return float(np.mean(self.rewards)) if len(self.rewards) else 0.0


def rollout(
    env: Any,
    choose: Callable[[int, int], int],
    decisions: int,
    warmup: int = 0,
    start: tuple[int, int] | None = None,
    on_reset: Callable[[], None] | None = None,
) -> Rollout:
    """Reset `env` settled at `start` buckets (default: the middle state), then take `warmup` + `decisions`
    actions `choose(state, i)` (i counts from 0 over both), measuring the rewards of the last `decisions`.
    `on_reset` is called once the robot stands settled, before the first action (replays start recording).
    """
    options = None if start is None else {"arm_bucket": int(start[0]), "hand_bucket": int(start[1])}
    state, _ = env.reset(options=options)
    if on_reset is not None:
        on_reset()
    states = np.empty(warmup + decisions, dtype=np.int64)
    rewards = np.empty(decisions)
    for i in range(warmup + decisions):
        states[i] = state
        state, reward, _, _, _ = env.step(int(choose(state, i)))
        raise_if_stopped()  # a long evaluation or replay still stops within one decision
        if i >= warmup:
            rewards[i - warmup] = reward
    return Rollout(rewards, states)


def policy_rollout(env: Any, policy: np.ndarray, decisions: int, warmup: int = 0) -> Rollout:
    """A state -> action `policy` from the settled middle state."""
    return rollout(env, lambda state, _: policy[state], decisions, warmup)


def gait_rollout(
    env: Any, start: tuple[int, int], actions: Sequence[int], cycles: int = 5, warmup_cycles: int = 1
) -> Rollout:
    """`actions` repeated from a settled `start`: `warmup_cycles` unmeasured cycles, then `cycles` measured."""
    length = len(actions)
    return rollout(env, lambda _, i: actions[i % length], cycles * length, warmup_cycles * length, start)


def gait_speed(
    env: Any, start: tuple[int, int], actions: Sequence[int], cycles: int = 5, warmup_cycles: int = 1
) -> float:
    """Mean reward per decision (metres) of repeating `actions` from a settled `start`, after warm-up cycles."""
    return gait_rollout(env, start, actions, cycles, warmup_cycles).speed
