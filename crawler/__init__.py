"""crawler: a physics-based (MuJoCo) crawler-robot learning testbed.

Importing the package registers the Gymnasium environments `Crawler-v0`, `CrawlerClassic-v0` and
`CrawlerContinuous-v0`. Layers, each a sub-package:
`envs` (robots), `oracle` (the optimal gait), `runs` (the training loop, run folders), `studies` (many runs),
`cli` (the `crawler` command); `record` is the one package that talks to rerun, `learners` (beside this
package) the agents. The names below are the Python API; the training ones load on first use.
"""

from __future__ import annotations

# First, before anything heavy loads: in the `crawler` command a Ctrl-C or SIGTERM while it imports exits 130/143
# in one line, not a KeyboardInterrupt traceback from inside numpy or mujoco.
from crawler import stopping as _stopping

_stopping.arm_for_the_command()

from gymnasium.envs.registration import register, registry  # noqa: E402

from crawler.errors import CrawlerError  # noqa: E402
from crawler.lazy import lazy_face  # noqa: E402

__version__ = "0.1.0"

# Loaded on first use, so `import crawler` for the environment alone does not pull in rerun and the loop, nor
# mujoco before `gymnasium.make` needs it (the registrations below name the classes by their module path).
_LAZY = {
    "CrawlerEnv": "envs",
    "EnvConfig": "envs",
    "RunConfig": "runs",
    "TrainingRun": "runs",
    "agent_for": "runs",
    "load_run": "runs",
    "start_session": "runs",
    "resume_session": "runs",
    "solve_oracle": "oracle",
    "yardstick": "oracle",
}

__all__ = ["CrawlerError", *_LAZY]

__getattr__ = lazy_face(__name__, _LAZY)


if "Crawler-v0" not in registry:
    register(id="Crawler-v0", entry_point="crawler.envs.registration:crawler_env", max_episode_steps=1000)
if "CrawlerClassic-v0" not in registry:
    register(id="CrawlerClassic-v0", entry_point="crawler.envs.registration:classic_env", max_episode_steps=1000)
if "CrawlerContinuous-v0" not in registry:
    register(id="CrawlerContinuous-v0", entry_point="crawler.envs.registration:continuous_env", max_episode_steps=1000)
