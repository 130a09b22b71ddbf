"""Domain randomisation of a training run: the friction and mass scales of each block of decisions, drawn from a
generator seeded by the run's seed and the block's index only, so a resumed run needs no state to draw the same.
"""

from __future__ import annotations

import numpy as np

from crawler.runs.config import RunConfig

# Mixed into the block generator's seed, so its draws are not the agent's (seeded with the same run seed).
BLOCK_STREAM = 7919


def block_scales(config: RunConfig, block: int) -> tuple[float, float]:
    """(friction_scale, mass_scale) of the training robot in block `block` (decisions block · randomise_block
    on): the run's own scales times factors drawn uniformly in its ranges; a scale not randomised stays."""
    # Both factors are always drawn, so randomising mass too leaves the friction draws as they were.
    draws = np.random.default_rng([config.seed, BLOCK_STREAM, block]).random(2)
    scales = []
    for scale, bounds, draw in zip(
        (config.env_config.friction_scale, config.env_config.mass_scale),
        (config.randomise_friction, config.randomise_mass),
        draws,
        strict=True,
    ):
        if bounds is not None:
            low, high = bounds
            scale *= low + float(draw) * (high - low)
        scales.append(scale)
    return scales[0], scales[1]
