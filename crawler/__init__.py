"""crawler: a physics-based (MuJoCo) crawler-robot learning testbed.

Importing the package registers the Gymnasium environment `Crawler-v0`. Layers, each a sub-package:
`envs` (robots), `oracle` (the optimal gait), `runs` (the training loop, run folders), `studies` (many runs),
`cli` (the `crawler` command); `record` is the one package that talks to rerun, `learners` (beside this
package) the agents. The names below are the Python API; the training ones load on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

from gymnasium.envs.registration import register, registry

from crawler.envs import CrawlerEnv, EnvConfig
from crawler.errors import CrawlerError

__version__ = "0.1.0"

# Loaded on first use, so `import crawler` for the environment alone does not pull in rerun and the loop.
_LAZY = {
    "RunConfig": "crawler.runs",
    "TrainingRun": "crawler.runs",
    "agent_for": "crawler.runs",
    "load_run": "crawler.runs",
    "start_session": "crawler.runs",
    "resume_session": "crawler.runs",
    "solve_oracle": "crawler.oracle",
    "yardstick": "crawler.oracle",
}

__all__ = ["CrawlerEnv", "CrawlerError", "EnvConfig", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'crawler' has no attribute {name!r}")


if "Crawler-v0" not in registry:
    register(id="Crawler-v0", entry_point="crawler.envs.crawler_env:CrawlerEnv", max_episode_steps=1000)
if "CrawlerClassic-v0" not in registry:
    register(id="CrawlerClassic-v0", entry_point="crawler.envs.classic:ClassicCrawlerEnv", max_episode_steps=1000)
