"""Summary statistics of episode returns: mean, standard error and a 95% confidence interval."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

#: the result columns of one episode, as the sweep table and the report show them
EPISODE_KEYS = (
    "seed",
    "reached_goal",
    "discounted_return",
    "total_reward",
    "steps",
    "reason",
    "mean_planning_time",
)


@dataclass(frozen=True)
class Summary:
    n: int
    mean: float
    stderr: float

    @property
    def ci95(self) -> tuple[float, float]:
        """Normal-approximation 95% interval of the mean (t-quantile for small n)."""
        q = _t975(self.n - 1)
        return (self.mean - q * self.stderr, self.mean + q * self.stderr)

    def as_dict(self) -> dict[str, float]:
        lo, hi = self.ci95
        return {
            "n": self.n,
            "mean": self.mean,
            "stderr": self.stderr,
            "ci95_low": lo,
            "ci95_high": hi,
        }


def summarize(values: Sequence[float]) -> Summary:
    n = len(values)
    if n == 0:
        return Summary(0, math.nan, math.nan)
    mean = sum(values) / n
    if n == 1:
        return Summary(1, mean, math.nan)
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return Summary(n, mean, math.sqrt(var / n))


def _t975(df: int) -> float:
    """Two-sided 95% Student-t quantile (table for small df, 1.96 beyond)."""
    table = {
        1: 12.706,
        2: 4.303,
        3: 3.182,
        4: 2.776,
        5: 2.571,
        6: 2.447,
        7: 2.365,
        8: 2.306,
        9: 2.262,
        10: 2.228,
        15: 2.131,
        20: 2.086,
        30: 2.042,
        60: 2.000,
    }
    if df <= 0:
        return math.nan
    for k in sorted(table):
        if df <= k:
            return table[k]
    return 1.96


def wilson(successes: int, n: int) -> tuple[float, float]:
    """Wilson 95% interval of a success rate."""
    if n == 0:
        return (math.nan, math.nan)
    z = 1.96
    p = successes / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)
