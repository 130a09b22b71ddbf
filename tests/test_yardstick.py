"""The yardstick holds off the default robot: on mass × 2 and on 17 × 25 buckets, no rmax run of the test seeds
ends with a greedy gait faster than the oracle's yardstick, both run over the yardstick's steady window.

Those are the two variants where earlier oracles were beaten (by 17 % and by 10–24 %). Both are marked slow
(`pytest -m "not slow"` leaves them out). The whole table, over nine grids and robots, three agents and five other
seeds, is `crawler bench --yardstick` (README, "The yardstick"); it is too slow for the test run.
"""

from __future__ import annotations

import numpy as np
import pytest

from crawler.envs import EnvConfig
from crawler.envs.gaits import SPEED_RESOLUTION
from crawler.oracle import yardstick as yardstick_of
from crawler.runs import RunConfig
from crawler.studies import run_cells

SEEDS = [0, 1, 2, 3]

# variant: (environment, rmax's training decisions, the lowest median final fraction seen less a margin)
# Measured, final gaits over the steady window (mm/decision), seeds 0-3:
# - mass × 2, 3000 decisions: yardstick 7.961 (the model's best 12-move cycle); rmax ends at 7.509, 7.943,
#   7.961, 7.480 (median 97 %).
# - 17 × 25, 6000 decisions: yardstick 4.757 (a 20-move 3 × 7 stroke found by the local search; the best
#   model gait, 4.684, is a 2 × 6 one); rmax ends at 4.427, 4.414, 4.274, 4.302 (median 92 %), run from
#   their loops' entry states. On seeds 100-104 with 12,000 decisions two rmax runs reach 4.757 itself.
# Cost on a slow day of this 2-core machine: mass × 2 57 s of oracle + 65 s of training, 17 × 25 235 s + 187 s.
VARIANTS = {
    "mass2": (EnvConfig(mass_scale=2.0), 3000, 0.85),
    "17x25": (EnvConfig(arm_buckets=17, hand_buckets=25), 6000, 0.8),
}
# 17 x 25 is the suite's largest cost (7 minutes here); the whole table is `crawler bench --yardstick`.


@pytest.mark.slow
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_no_rmax_run_ends_above_the_yardstick(variant: str) -> None:
    env_config, decisions, median_floor = VARIANTS[variant]
    yardstick = yardstick_of(env_config)
    configs = [
        RunConfig(agent="rmax", decisions=decisions, seed=seed, eval_interval=decisions // 5, env_config=env_config)
        for seed in SEEDS
    ]
    speeds = [r.final_gait_speed for r in run_cells(configs, yardstick, jobs=2)]
    assert max(speeds) <= yardstick + SPEED_RESOLUTION, f"a learned gait beat the yardstick: {speeds} > {yardstick}"
    # Not vacuous: rmax gets close, so a yardstick that missed a faster gait would show.
    assert np.median(speeds) >= median_floor * yardstick, speeds
