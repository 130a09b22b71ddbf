"""Every pair's mean reward as the oracle measures it (`pair_means`): the model of the same random walk the yardstick
is solved from, cached on disk beside it. It is what the agent told the true means (`learners.Informed`) plans on.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from crawler.atomic import write_atomically
from crawler.envs import N_ACTIONS, EnvConfig
from crawler.errors import CrawlerError
from crawler.oracle.model import walk_model
from crawler.oracle.result import OracleMethod, cache_file, cache_lock, oracle_cache_key
from crawler.oracle.solve import default_walk_decisions
from crawler.progress import ProgressCallback


def means_file(env_config: EnvConfig, cache_dir: Path | None = None) -> Path:
    """Where the means of `env_config` are cached: beside its yardstick, under the same key."""
    yardstick_file = cache_file(oracle_cache_key(env_config), cache_dir)
    return yardstick_file.with_name(yardstick_file.name.replace("oracle-", "means-").replace(".json", ".npy"))


def pair_means(
    env_config: EnvConfig, cache_dir: Path | None = None, on_progress: ProgressCallback | None = None
) -> np.ndarray:
    """(n_states, 4) mean reward of every pair: the classic robot's exact model, or the physics robot's from the
    oracle's own walk (its default method's length and seed, so the yardstick's model); 0 for illegal pairs.
    Cached by `means_file`; the walk takes about as long as the yardstick's (`crawler optimal` prints it)."""
    path = means_file(env_config, cache_dir)
    n_states = env_config.arm_buckets * env_config.hand_buckets
    cached = _read(path, n_states)
    if cached is not None:
        return cached
    with cache_lock(path):
        cached = _read(path, n_states)
        if cached is not None:
            return cached
        env = env_config.make()
        try:
            known = env.known_model()
            if known is not None:  # the classic robot: (next states, rewards), exact
                means = np.where(env.action_masks == 1, known[1], 0.0)
            else:
                walk = walk_model(env, default_walk_decisions(env), OracleMethod().seed, on_progress)
                means = np.nan_to_num(np.where(env.action_masks == 1, walk.mean_reward(), 0.0))
        finally:
            env.close()
        with contextlib.suppress(OSError, CrawlerError):  # a cache we cannot write is skipped, never fatal
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomically(path, lambda handle: np.save(handle, means))
    return means


def _read(path: Path, n_states: int) -> np.ndarray | None:
    """The cached means if intact (the right shape, finite), else None (walk again)."""
    try:
        means = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None
    if means.shape != (n_states, N_ACTIONS) or means.dtype.kind != "f" or not np.isfinite(means).all():
        return None
    return means
