"""Branch-free helpers for generated code: ``popcount`` (LLVM's ``ctpop``, one instruction on
x86-64 with POPCNT), used to count a bool fluent's true instances over a constant set as
``popcount(mask & SET)`` instead of a data-dependent loop; ``select(c, a, b)``, an ``if`` whose
arms are both computed (call arguments), so LLVM emits a select instead of a branch (it
inlines ``select``; numba-level inlining only costs compile time, see ``rng``)."""

from __future__ import annotations

from typing import Any

from numba import njit
from numba.core import types
from numba.extending import intrinsic


@intrinsic
def popcount(typingctx: Any, x: Any) -> Any:  # pragma: no cover - typed by numba
    """The number of set bits of an integer (same integer type)."""
    if not isinstance(x, types.Integer):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.ctpop(args[0])

    return x(x), codegen


@njit(cache=True)
def select(c, a, b):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``a if c else b`` with both already computed (the caller guarantees both are safe)."""
    return a if c else b
