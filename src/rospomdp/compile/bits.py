"""Bit tricks for generated code: ``popcount`` (LLVM's ``ctpop``, one instruction on x86-64
with POPCNT), used to count a bool fluent's true instances over a constant set as
``popcount(mask & SET)`` instead of a data-dependent loop."""

from __future__ import annotations

from typing import Any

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
