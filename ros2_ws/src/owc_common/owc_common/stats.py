"""95 % intervals of a mean, one formula for every figure the project reports.

Why Student's t and not 1.96: the intervals are over a handful of values as often as over
thousands: 3 seeds of a grid cell (t = 4.30 with 2 degrees of freedom, more than twice 1.96)
or the 10 episodes of ``make demo`` (t = 2.26). 1.96 there claims a precision the data do not
have; beyond 10 degrees of freedom the two agree to within 0.26 and converge.

Used by owc_policy.learning.evaluate (per-episode success), owc_bringup.graph_report (the
graph's arrival rates) and benchmarks/grid_report.py (between seeds).
"""
from __future__ import annotations

import math
from typing import Sequence, Tuple

# Two-sided 95 % quantiles of Student's t for 1..10 degrees of freedom (standard tables).
# Beyond 10 df, 1.96 + 2.6 / df is within 0.01 of the quantile.
T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)


def t95(df: int) -> float:
    """Two-sided 95 % Student t quantile for ``df`` >= 1 degrees of freedom."""
    if df < 1:
        raise ValueError(f"t95: df={df} must be >= 1 (an interval needs two values or more)")
    return T95[df - 1] if df <= len(T95) else 1.96 + 2.6 / df


def mean_ci95(values: Sequence[float]) -> Tuple[float, float]:
    """(mean, half-width of its 95 % t interval); the half-width is NaN for a single value and
    the mean NaN for none (nothing to estimate, said as NaN rather than a made-up 0).
    """
    n = len(values)
    if n == 0:
        return float("nan"), float("nan")
    mean = math.fsum(values) / n
    if n < 2:
        return mean, float("nan")
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))
    return mean, t95(n - 1) * sd / math.sqrt(n)
