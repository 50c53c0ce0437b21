"""Compile (or load from numba's cache) the helpers every generated model calls, so the first
model after set-up pays only for its own code. ``compile_model(model)`` warms a model itself."""

from __future__ import annotations

import numpy as np

from rospomdp.compile import bits, rng
from rospomdp.compile.progress import compiling


def warm_shared() -> int:
    """Compile the ``rng``/``bits`` helpers for the argument types generated code passes
    (cached next to their sources); returns how many signatures were compiled or loaded."""
    stream = rng.seed_stream(0)
    x, k = np.uint64(1), np.int64(1)
    with compiling("shared model helpers (rng, bits)"):
        rng.rand01(stream)
        rng.skip(x, k)
        rng.out_at(x, k)
        rng.hi32(x)
        rng.lo32(x)
        rng.u32_at(x, k, k)
        rng.bern_threshold32(0.5)
        bits.select(True, 1.0, 2.0)
        bits.select(True, np.int64(1), np.int64(2))
        bits.select(True, False, True)
    fns = (rng.rand01, rng.skip, rng.out_at, rng.hi32, rng.lo32, rng.u32_at)
    return sum(len(f.signatures) for f in (*fns, rng.bern_threshold32, bits.select))
