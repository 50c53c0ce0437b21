"""Explicit random streams for compiled code: SplitMix64 on a ``uint64[1]`` state array.

Every compiled sampler takes its stream as an argument (no hidden global state), so the same
seed replays the same episode in any process or thread, and parallel workers get independent
streams (``seed_stream(seed, worker)``). About 1 ns per draw (shared/notes/numba.md §3).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0


@njit(inline="always", cache=True)
def next_u64(st):  # pragma: no cover - compiled
    z = st[0] + _GOLDEN
    st[0] = z
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(inline="always", cache=True)
def rand01(st):  # pragma: no cover - compiled
    """A uniform float in [0, 1) with 53 random bits."""
    return (next_u64(st) >> _S11) * _INV53


@njit(inline="always", cache=True)
def randint(st, n):  # pragma: no cover - compiled
    """A uniform int in [0, n)."""
    return np.int64(rand01(st) * n)


def seed_stream(seed: int, worker: int = 0) -> np.ndarray:
    """A fresh stream state for ``(seed, worker)``; distinct workers get unrelated streams."""
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFFFFFFFFFF, int(worker)])
    return ss.generate_state(1, dtype=np.uint64).copy()
