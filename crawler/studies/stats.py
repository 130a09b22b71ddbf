"""Statistics over seeds: the median with a percentile-bootstrap interval, and Wilson's interval for a
fraction (Agarwal et al. 2021's reporting practice).
"""

from __future__ import annotations

import inspect
import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 9999
BOOTSTRAP_SEED = 0  # fixed so that the same results always give the same intervals


def wilson_interval(successes: int, trials: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion; (NaN, NaN) with no trials."""
    if trials <= 0:
        return float("nan"), float("nan")
    # Lazy: scipy (0.2 s) loads only when an interval is computed
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    # Clamp rounding noise: at 0 or n successes one end is exactly 0 or 1.
    return max(0.0, centre - half), min(1.0, centre + half)


def _bootstrap_random(seed: int) -> dict[str, Any]:
    """scipy >= 1.15 takes `rng`; older versions only `random_state`."""
    # Lazy: scipy (0.2 s) loads only when an interval is computed
    import scipy.stats

    name = "rng" if "rng" in inspect.signature(scipy.stats.bootstrap).parameters else "random_state"
    return {name: np.random.default_rng(seed)}


def median_ci(
    values: np.ndarray | Sequence[float], confidence: float = CONFIDENCE, seed: int = BOOTSTRAP_SEED
) -> tuple[float, float, float]:
    """Median with a percentile-bootstrap confidence interval over axis 0: (median, low, high).

    Degenerate samples need no resampling: no values give NaNs, one value or identical values give that value.
    With more than one column (axis 1) each column gets its own median and interval (used for the curves).
    """
    data = np.asarray(values, dtype=float)
    if data.shape[0] == 0:
        nan = _scalar(np.full(data.shape[1:], np.nan))  # a float, or a row of them for columns
        return nan, nan, nan
    median = np.median(data, axis=0)
    constant = np.all(data == data[0], axis=0)
    if data.shape[0] == 1 or np.all(constant):
        return _scalar(median), _scalar(median), _scalar(median)
    # Lazy: scipy (0.2 s) loads only when an interval is computed
    from scipy.stats import bootstrap

    with warnings.catch_warnings():
        # Constant columns of a curve (all seeds still at zero) are handled below; their warnings are noise.
        warnings.simplefilter("ignore")
        result = bootstrap(
            (data,),
            np.median,
            n_resamples=BOOTSTRAP_RESAMPLES,
            confidence_level=confidence,
            method="percentile",
            axis=0,
            vectorized=True,
            **_bootstrap_random(seed),
        )
    low = np.where(constant, median, result.confidence_interval.low)
    high = np.where(constant, median, result.confidence_interval.high)
    return _scalar(median), _scalar(low), _scalar(high)


def _scalar(value: np.ndarray) -> Any:  # a float for one column, an array for several: median_ci's callers know
    array = np.asarray(value, dtype=float)
    return float(array) if array.ndim == 0 else array
