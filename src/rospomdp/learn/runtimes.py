"""Refitting skill durations: the family a PLP declares, fitted to logged durations.

The families and how the simulated world samples them are in ``execution.world`` (``Runtime``):
``uniform(lower_bound, upper_bound)``, ``normal(mean, variance)``, ``gamma(k-shape, scale)``
(the Achieve schema names the scale ``alpha-shape``, the Observe schema ``Θ-scale``; both are
read as the scale θ, mean = kθ) and ``exp(lambda-rate)``.
"""

from __future__ import annotations

import math

import numpy as np


def fit(family: str, x: np.ndarray) -> tuple[float, ...]:
    """Estimates of the family's parameters from durations ``x`` (file order of ``_PARAMS``).

    uniform: the unbiased ``((n min - max)/(n-1), (n max - min)/(n-1))``; normal: mean and
    unbiased variance; gamma: maximum likelihood (Minka's start + Newton on the shape),
    scale = mean / shape; exp: rate = 1 / mean (maximum likelihood).
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    if family == "uniform":
        lo, hi = float(x.min()), float(x.max())
        if n < 2 or hi == lo:
            return lo, hi
        return (n * lo - hi) / (n - 1), (n * hi - lo) / (n - 1)
    if family == "normal":
        return float(x.mean()), float(x.var(ddof=1)) if n > 1 else 0.0
    if family == "exp":
        return (1.0 / float(x.mean()),)
    if family == "gamma":
        k = gamma_shape(x)
        return k, float(x.mean()) / k
    raise ValueError(family)


def gamma_shape(x: np.ndarray) -> float:
    """Maximum-likelihood gamma shape: solves ln k - ψ(k) = ln mean(x) - mean(ln x)."""
    x = np.maximum(np.asarray(x, dtype=float), 1e-12)
    s = math.log(float(x.mean())) - float(np.log(x).mean())
    if s <= 1e-12:
        return 1e6
    k = (3 - s + math.sqrt((s - 3) ** 2 + 24 * s)) / (12 * s)
    for _ in range(50):
        f = math.log(k) - digamma(k) - s
        df = 1 / k - trigamma(k)
        step = f / df
        k = max(k - step, k / 10)
        if abs(step) < 1e-10 * k:
            break
    return k


def digamma(x: float) -> float:
    """ψ(x) by recurrence up to 6 and the asymptotic series (error < 1e-12)."""
    out = 0.0
    while x < 6:
        out -= 1 / x
        x += 1
    f = 1 / (x * x)
    return out + math.log(x) - 0.5 / x - f * (1 / 12 - f * (1 / 120 - f * (1 / 252 - f / 240)))


def trigamma(x: float) -> float:
    """ψ'(x) by recurrence up to 6 and the asymptotic series."""
    out = 0.0
    while x < 6:
        out += 1 / (x * x)
        x += 1
    f = 1 / (x * x)
    return out + 1 / x + f / 2 + f / x * (1 / 6 - f * (1 / 30 - f * (1 / 42 - f / 30)))


def fit_with_interval(
    family: str, x: np.ndarray, seed: int = 0, reps: int = 400
) -> tuple[tuple[float, ...], list[tuple[float, float]]]:
    """``fit`` plus a 95 % percentile-bootstrap interval for each parameter."""
    x = np.asarray(x, dtype=float)
    est = fit(family, x)
    if len(x) < 2:
        return est, [(v, v) for v in est]
    if family == "uniform":  # (min - a) / (b - a) ~ Beta(1, n): exact quantiles, not bootstrap
        n, lo, hi = len(x), float(x.min()), float(x.max())
        r = (hi - lo) * n / (n - 1)
        q_lo, q_hi = (1 - (1 - q) ** (1 / n) for q in (0.025, 0.975))
        return est, [(lo - r * q_hi, lo - r * q_lo), (hi + r * q_lo, hi + r * q_hi)]
    rng = np.random.default_rng(seed)
    boots = np.array([fit(family, rng.choice(x, len(x))) for _ in range(reps)])
    lo = np.quantile(boots, 0.025, axis=0)
    hi = np.quantile(boots, 0.975, axis=0)
    return est, [(float(a), float(b)) for a, b in zip(lo, hi, strict=True)]
