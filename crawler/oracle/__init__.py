"""The optimal-gait oracle, the yardstick of every learning figure: the discretised crawler's model measured
from continuous motion (`model`), solved exactly (`solvers`), its candidate gaits executed in the simulator
(`solve`), and the result with its disk cache (`result`). `solve_oracle` is its face.
"""

from crawler.oracle.model import DeterministicModel, WalkModel, walk_model
from crawler.oracle.result import DEFAULT_GAMMAS, ORACLE_VERSION, OracleResult, default_cache_dir, oracle_cache_key
from crawler.oracle.solve import cycle_speed, solve_oracle
from crawler.oracle.solvers import (
    RviResult,
    best_cycles,
    discounted_policy,
    follow_policy,
    max_mean_cycle,
    relative_value_iteration,
)

__all__ = [
    "DEFAULT_GAMMAS",
    "ORACLE_VERSION",
    "DeterministicModel",
    "OracleResult",
    "RviResult",
    "WalkModel",
    "best_cycles",
    "cycle_speed",
    "default_cache_dir",
    "discounted_policy",
    "follow_policy",
    "max_mean_cycle",
    "oracle_cache_key",
    "relative_value_iteration",
    "solve_oracle",
    "walk_model",
]
