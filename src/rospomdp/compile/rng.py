"""Explicit random streams for compiled code: SplitMix64 on a ``uint64[1]`` state array.

Every compiled sampler takes its stream as an argument (no hidden global state), so the same
seed replays the same episode in any process or thread, and parallel workers get independent
streams (``seed_stream(seed, worker)``). About 1 ns per draw.

SplitMix64 is counter-based: output ``k`` (0-based) after state ``x`` is
``mix64(x + (k+1)*G)``. ``out_at`` + ``skip`` let generated loops take their draws without a
loop-carried state (so LLVM can vectorise them); Bernoulli loops take two 32-bit draws from
each output (``u32_at``, ``bern_threshold32``: probabilities to within 2**-32).

The functions generated models call are ordinary cached numba functions: LLVM inlines them
into the caller just the same (equal or better step speed), while numba-level inlining
(``inline="always"``) re-types and re-lowers their bodies at every call site, which made the
cold compile of a large model about twice as long (``benchmarks/rddl.py --cold-compile``).
``mix64``, ``next_u64`` and ``randint`` (the search kernel's) stay inlined at numba level.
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


_S32 = np.uint64(32)
_M32 = np.uint64(0xFFFFFFFF)
_U32 = 4294967296.0  # 2**32
_U32_2 = 8589934592  # 2**33: a threshold above every 32-bit draw


@njit(inline="always", cache=True)
def mix64(z):  # pragma: no cover - compiled
    """SplitMix64's output function of the counter value ``z``."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(inline="always", cache=True)
def next_u64(st):  # pragma: no cover - compiled
    z = st[0] + _GOLDEN
    st[0] = z
    return mix64(z)


@njit(cache=True)
def rand01(st):  # pragma: no cover - compiled
    """A uniform float in [0, 1) with 53 random bits."""
    return (next_u64(st) >> _S11) * _INV53


@njit(cache=True)
def skip(x, n):  # pragma: no cover - compiled
    """The stream state after ``n`` draws from state ``x``."""
    return x + np.uint64(n) * _GOLDEN


@njit(cache=True)
def out_at(x, k):  # pragma: no cover - compiled
    """The 64-bit output ``k`` (0-based) of the stream at state ``x``."""
    return mix64(x + np.uint64(k + 1) * _GOLDEN)


@njit(cache=True)
def hi32(z):  # pragma: no cover - compiled
    """The high 32 bits of an output, as int64 in [0, 2**32)."""
    return np.int64(z >> _S32)


@njit(cache=True)
def lo32(z):  # pragma: no cover - compiled
    """The low 32 bits of an output, as int64 in [0, 2**32)."""
    return np.int64(z & _M32)


@njit(cache=True)
def u32_at(x, j, m):  # pragma: no cover - compiled
    """32-bit draw ``j`` of a block of ``n`` (``m = n // 2``) taken from the first
    ``(n + 1) // 2`` outputs at state ``x``: for ``j < m`` the high half of output ``j``, for
    ``m <= j < 2m`` the low half of output ``j - m``, for ``j = 2m`` (odd ``n``) the high half
    of output ``m``. Generated loops take the pairs ``(k, k + m)`` from one output each."""
    if j < m:
        return hi32(out_at(x, j))
    if j < 2 * m:
        return lo32(out_at(x, j - m))
    return hi32(out_at(x, m))


@njit(cache=True)
def bern_threshold32(p):  # pragma: no cover - compiled
    """An int64 ``t`` with ``u < t`` (``u`` a 32-bit draw) true with probability
    ``floor(p * 2**32) / 2**32``, i.e. ``p`` to within 2**-32 below, for ``p`` in [0, 1];
    ``p >= 1`` -> always (2**32 or more), ``p <= 0`` or NaN -> never. This 32-bit resolution
    (not ``rand01``'s 53 bits) is what Bernoulli draws in generated loops get."""
    if p < 2.0:
        return np.int64((p if p > -1.0 else -1.0) * _U32)
    return np.int64(_U32_2) if p >= 2.0 else np.int64(0)


@njit(inline="always", cache=True)
def randint(st, n):  # pragma: no cover - compiled
    """A uniform int in [0, n) (``rand01(st) * n``, truncated)."""
    return np.int64((next_u64(st) >> _S11) * _INV53 * n)


def seed_stream(seed: int, worker: int = 0) -> np.ndarray:
    """A fresh stream state for ``(seed, worker)``; distinct workers get unrelated streams."""
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFFFFFFFFFF, int(worker)])
    return ss.generate_state(1, dtype=np.uint64).copy()
