"""Hand-written gaits for any crawler discretisation (run them with `crawler.envs.rollout.gait_speed`).

The forward gait reaches forward with the arm raised, plants the hand, and drags the body while the hand
folds; `reverse_gait` plays the same bucket cycle backwards.
"""

from __future__ import annotations

from collections.abc import Sequence

from crawler.envs.actions import ARM_DOWN, ARM_UP, HAND_DOWN, HAND_UP, INVERSE_ACTION
from crawler.envs.crawler_env import CrawlerEnv


def handwritten_gait(env: CrawlerEnv) -> tuple[tuple[int, int], list[int]]:
    """A forward gait for `env`'s discretisation: (start buckets, one cycle of actions).

    Hand low, raise the arm two buckets (about 15° on the default 9 buckets), unfold the hand ~60°, lower the
    arm back, fold the hand: the hand tip grips and pulls the torso forward while it folds.
    """
    arm_steps = max(1, round(env.arm_buckets * 2 / 9))
    hand_steps = max(1, round(env.hand_buckets * 5 / 13))
    # Just above the middle arm bucket, hand one bucket above fully folded; clipped to fit the cycle.
    start = (
        max(0, min(env.arm_buckets // 2 + 1, env.arm_buckets - 1 - arm_steps)),
        max(0, min(1, env.hand_buckets - 1 - hand_steps)),
    )
    actions = [ARM_UP] * arm_steps + [HAND_UP] * hand_steps + [ARM_DOWN] * arm_steps + [HAND_DOWN] * hand_steps
    return start, actions


def reverse_gait(start: tuple[int, int], actions: Sequence[int]) -> tuple[tuple[int, int], list[int]]:
    """The same bucket cycle traversed backwards (it starts and ends in the same state)."""
    return start, [INVERSE_ACTION[a] for a in reversed(actions)]
