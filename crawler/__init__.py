"""crawler: a physics-based (MuJoCo) crawler-robot learning testbed.

Importing the package registers the Gymnasium environment `Crawler-v0`.
"""

from gymnasium.envs.registration import register, registry

from crawler.env import CrawlerEnv
from crawler.errors import CrawlerError

__all__ = ["CrawlerEnv", "CrawlerError"]
__version__ = "0.1.0"

if "Crawler-v0" not in registry:
    register(id="Crawler-v0", entry_point="crawler.env:CrawlerEnv", max_episode_steps=1000)
