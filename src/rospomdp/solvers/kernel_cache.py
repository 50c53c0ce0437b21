"""The disk cache of the planners' numba kernels, keyed by every source they are built from.

numba stamps a cached function with its own file only (shared/notes/numba.md, pitfall g): a
kernel that inlines helpers from another file would load stale machine code after that file
changed. ``kernel(sig)`` compiles like ``njit(sig, cache=True)`` but stamps the cache entry with
a digest of every file in ``KERNEL_SOURCES`` as well, so editing any of them recompiles every
kernel once. A kernel module that imports compiled code from a new file adds it here
(``tests/solvers/test_kernel_cache.py`` checks the list against the imports).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numba import njit
from numba.core.caching import CompileResultCacheImpl, FunctionCache

_PKG = Path(__file__).resolve().parents[1]

#: every file whose code the solvers' cached kernels contain, relative to ``rospomdp/``
KERNEL_SOURCES: tuple[str, ...] = (
    "compile/api.py",
    "compile/rng.py",
    "solvers/tables.py",
    "solvers/pomcp_kernel.py",
    "solvers/despot_kernel.py",
)


def sources_digest() -> str:
    """sha256 over the contents of ``KERNEL_SOURCES`` (in order)."""
    h = hashlib.sha256()
    for rel in KERNEL_SOURCES:
        h.update(rel.encode())
        h.update((_PKG / rel).read_bytes())
    return h.hexdigest()


SOURCES_DIGEST = sources_digest()


class _StampedLocator:
    """numba's own cache locator, with the sources digest added to its source stamp."""

    def __init__(self, inner: Any):
        self._inner = inner

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def get_source_stamp(self) -> Any:
        return (self._inner.get_source_stamp(), SOURCES_DIGEST)


class _StampedImpl(CompileResultCacheImpl):  # type: ignore[misc]
    def __init__(self, py_func: Any):
        super().__init__(py_func)
        self._locator = _StampedLocator(self._locator)


class KernelCache(FunctionCache):  # type: ignore[misc]
    _impl_class = _StampedImpl


def kernel(sig: Any, **options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``njit(sig, cache=True, **options)`` with the cache entry keyed by ``SOURCES_DIGEST``."""

    def deco(fn: Callable[..., Any]) -> Any:
        disp = njit(**options)(fn)
        disp._cache = KernelCache(fn)
        disp.compile(sig)
        disp.disable_compile()
        return disp

    return deco
