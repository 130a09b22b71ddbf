"""Crawler robots as Gymnasium environments: the MuJoCo simulator (`physics`), the bucket MDP on top of it
(`crawler_env`), the CS188 kinematic crawler (`classic`, drawn by `classic_view`), the bucket grid both share
(`grid`), their settings (`config`), the four actions, hand-written gaits, and the one rollout that runs a
fixed policy or gait and measures it.
"""

from crawler.envs.actions import ACTION_MOVES, ACTION_NAMES, ARM_DOWN, ARM_UP, HAND_DOWN, HAND_UP, N_ACTIONS
from crawler.envs.classic import ClassicCrawlerEnv
from crawler.envs.config import ROBOTS, CrawlerRobot, EnvConfig
from crawler.envs.crawler_env import CrawlerEnv
from crawler.envs.physics import CrawlerPhysics, default_xml_file

__all__ = [
    "ACTION_MOVES",
    "ACTION_NAMES",
    "ARM_DOWN",
    "ARM_UP",
    "HAND_DOWN",
    "HAND_UP",
    "N_ACTIONS",
    "ROBOTS",
    "ClassicCrawlerEnv",
    "CrawlerEnv",
    "CrawlerPhysics",
    "CrawlerRobot",
    "EnvConfig",
    "default_xml_file",
]
