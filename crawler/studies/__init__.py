"""Studies over many runs: the engine that runs (configuration, seed) cells (`cells`), agents × seeds
comparisons (`compare`), statistics over seeds (`stats`), their reports (`reports`) and throughput
benchmarks (`bench`).
"""

from crawler.studies.cells import SeedResult, run_cell, run_cells
from crawler.studies.compare import AgentSummary, Comparison, compare, validate_comparison
from crawler.studies.stats import median_ci, wilson_interval

__all__ = [
    "AgentSummary",
    "Comparison",
    "SeedResult",
    "compare",
    "median_ci",
    "run_cell",
    "run_cells",
    "validate_comparison",
    "wilson_interval",
]
