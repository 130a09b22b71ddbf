"""The optimal-gait oracle, the yardstick of every learning figure: the discretised crawler's model measured
from continuous motion (`model`), solved exactly (`solvers`), its candidate gaits executed in the simulator
(`solve`), improved by local search (`search`), and the result with its disk cache (`result`).
`yardstick` (the speed) and `solve_oracle` (the speed with its certificate) are its face.
"""

from crawler.oracle.means import pair_means
from crawler.oracle.model import DeterministicModel, WalkModel, walk_model
from crawler.oracle.result import (
    DEFAULT_GAMMAS,
    ORACLE_VERSION,
    OracleMethod,
    OracleResult,
    default_cache_dir,
    oracle_cache_key,
)
from crawler.oracle.search import GaitJudge, local_search, neighbours
from crawler.oracle.solve import default_walk_decisions, solve_oracle, yardstick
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
    "GaitJudge",
    "OracleMethod",
    "OracleResult",
    "RviResult",
    "WalkModel",
    "best_cycles",
    "default_cache_dir",
    "default_walk_decisions",
    "discounted_policy",
    "follow_policy",
    "local_search",
    "max_mean_cycle",
    "neighbours",
    "oracle_cache_key",
    "pair_means",
    "relative_value_iteration",
    "solve_oracle",
    "walk_model",
    "yardstick",
]
