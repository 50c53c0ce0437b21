"""rospomdp.compile: the model lowered to disk-cached numba functions.

``compile_model(model, cache_dir=None) -> CompiledModel`` generates Python source for
``step``/``legal``/``init`` (signatures in ``compile.api``), writes it to a content-named module
in the cache (``cache_dir``, ``$ROSPOMDP_CACHE`` or ``~/.cache/rospomdp/compiled``) and loads it;
a second process with the same model loads numba's cached machine code without compiling.

Observation ids: for ground action ``a``, the id is the mixed-radix number of the values of the
observation fluents ``a``'s schema observes (``ActionDef.observes``; every observation fluent
when None), in ``grounding.observ`` order, ``-1`` for an invalid action. For a PLP action that
is just its ``obsrv_<name>`` enum index. Symbols: the value's name for a single observed ground
fluent named by ``observes`` (``success``, ``observed_true``), else ``name(args)=value`` pairs
joined by ``;``; ``invalid`` for -1; ``none`` for an action that observes nothing. When the
radix product would not fit in 62 bits (or a fluent is unbounded) the id is a 63-bit hash of the
values: ``obs_id(symbol)`` still works, ``obs_symbol(id)`` raises.

Compiles report their progress as log records (``compile.progress``); a front-end renders them
with ``show_compile_progress(sys.stderr)``. Warming the cache for a model is ``compile_model``
once; ``warm_shared()`` compiles the ``rng``/``bits`` helpers every model calls (set-up does it
once, so a new model pays only for its own code).

The lowered models of RDDL files are cached beside the compiled ones (``cache.cached_model``),
keyed by the files' content, so a warm run does not parse them again.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rospomdp.compile.cache import prune_cache
    from rospomdp.compile.compiled import CompiledModel, compile_model
    from rospomdp.compile.progress import compiling, show_compile_progress
    from rospomdp.compile.warm import warm_shared

#: where each public name lives; imported on first use, so ``rospomdp.compile.cache`` (the
#: model readers' cache) does not import numba
_HOME = {
    "CompiledModel": "compiled",
    "compile_model": "compiled",
    "compiling": "progress",
    "prune_cache": "cache",
    "show_compile_progress": "progress",
    "warm_shared": "warm",
}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module 'rospomdp.compile' has no attribute {name!r}")
    return getattr(importlib.import_module(f"rospomdp.compile.{_HOME[name]}"), name)


__all__ = [
    "CompiledModel",
    "compile_model",
    "compiling",
    "prune_cache",
    "show_compile_progress",
    "warm_shared",
]
