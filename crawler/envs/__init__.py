"""Crawler robots as Gymnasium environments: the MuJoCo simulator (`physics`), the bucket MDP on top of it
(`crawler_env`), the CS188 kinematic crawler (`classic`, drawn by `classic_view`), the bucket grid both share
(`grid`), what every robot offers (`robot`: the `CrawlerRobot` protocol), their settings (`config`), the four
actions, gaits and their one measurement (`gaits`), and the rollout underneath it (`rollout`).
"""

from crawler.envs.actions import ACTION_MOVES, ACTION_NAMES, ARM_DOWN, ARM_UP, HAND_DOWN, HAND_UP, N_ACTIONS
from crawler.envs.classic import ClassicCrawlerEnv
from crawler.envs.config import ROBOTS, EnvConfig
from crawler.envs.crawler_env import CrawlerEnv
from crawler.envs.physics import CrawlerPhysics, default_xml_file
from crawler.envs.robot import CrawlerRobot, ScalableRobot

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
    "ScalableRobot",
    "default_xml_file",
]
