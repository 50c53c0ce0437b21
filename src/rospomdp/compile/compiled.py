"""``compile_model(model) -> CompiledModel``: the model as cached numba functions + metadata.

The cache key is the model's content hash plus the generator's own hash, so a second process
with the same model imports the generated module and loads numba's cached machine code without
generating or compiling anything (``CompiledModel.generated`` / ``.cache_hits`` tell which
happened). Generating and loading is reported through ``compile.progress`` (a front-end shows
it with ``show_compile_progress``).
"""

from __future__ import annotations

import hashlib
import itertools
import logging
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np
from numba.core.errors import NumbaError

from rospomdp.compile.api import INVALID_OBS
from rospomdp.compile.cache import cache_root, import_module, module_path, write_if_absent
from rospomdp.compile.codegen import ObsCoding, generate, generator_hash, obs_coding, obs_hash
from rospomdp.compile.progress import compiling
from rospomdp.errors import ModelError, did_you_mean
from rospomdp.model.interpreter import array_to_state, state_to_array
from rospomdp.model.pomdp import INVALID, GroundAction, GroundKey, Model, Value

log = logging.getLogger(__name__)

#: observation symbol of an action that observes nothing
NO_OBS = "none"
#: enumerate at most this many symbols in ``observation_symbols``
MAX_SYMBOLS = 1 << 16


@dataclass(frozen=True)
class CompiledModel:
    """A model compiled to numba: ``step``, ``legal``, ``init`` follow ``compile.api``."""

    model: Model
    module: ModuleType = field(repr=False)
    step: Any = field(repr=False)
    legal: Any = field(repr=False)
    init: Any = field(repr=False)
    n_actions: int
    state_size: int
    action_names: tuple[str, ...]
    ground_actions: tuple[GroundAction, ...] = field(repr=False)
    discount: float
    horizon: int
    invalid_penalty: float
    model_hash: str
    path: str
    #: True if this process generated the source text (a cache miss on the module file)
    generated: bool
    #: numba cache hits when loading step/legal/init (3 on a fully warm load)
    cache_hits: int
    load_seconds: float
    _codings: tuple[ObsCoding, ...] = field(repr=False)
    _action_coding: tuple[int, ...] = field(repr=False)
    _sym_tables: dict[int, dict[str, int]] = field(default_factory=dict, repr=False, compare=False)

    def __repr__(self) -> str:
        """One line: which model, its sizes, and whether the code came from the cache."""
        how = "generated" if self.generated else f"from cache ({self.cache_hits} numba hits)"
        return (
            f"CompiledModel({self.model.name!r}: {self.n_actions} actions, "
            f"{self.state_size} state slots, horizon {self.horizon}, discount "
            f"{self.discount:g}; {how}, loaded in {self.load_seconds:.2f} s)"
        )

    # ---- states ----------------------------------------------------------------------------
    def state_from_dict(self, state: Mapping[GroundKey, Value]) -> np.ndarray:
        return state_to_array(self.model, state)

    def state_to_dict(self, arr: np.ndarray) -> dict[GroundKey, Value]:
        return array_to_state(self.model, arr)

    def new_state(self) -> np.ndarray:
        return np.zeros(self.state_size, dtype=np.int64)

    def action_index(self, name: str) -> int:
        """Index of a ground action by name (``robot_navigation(armadillo,a,b)``)."""
        try:
            return self.action_names.index(name)
        except ValueError:
            raise ModelError(
                f"unknown action '{name}'", None, did_you_mean(name, self.action_names)
            ) from None

    # ---- observations ----------------------------------------------------------------------
    def coding(self, action_index: int) -> ObsCoding:
        return self._codings[self._action_coding[action_index]]

    def _value_name(self, key: GroundKey, v: int) -> str:
        f = self.model.fluents[key[0]]
        if f.range == "bool":
            return "true" if v else "false"
        if f.range in self.model.types:
            objs = self.model.types[f.range].objects
            if 0 <= v < len(objs):
                return objs[v].lstrip("@")
        return str(v)

    def _value_of(self, key: GroundKey, text: str, symbol: str) -> int:
        """A value from its name; case, spaces and hyphens are forgiven (``observed true``),
        and an enum's index is accepted as is (``0``/``1``/``2``, as ROS-POMDP skills report)."""
        f = self.model.fluents[key[0]]
        norm = _norm(text)
        if f.range == "bool":
            if norm in ("true", "1"):
                return 1
            if norm in ("false", "0"):
                return 0
            names = ["true", "false"]
        elif f.range in self.model.types:
            names = [o.lstrip("@") for o in self.model.types[f.range].objects]
            normed = [_norm(n) for n in names]
            if norm in normed:
                return normed.index(norm)
            if norm.isdigit() and int(norm) < len(names):
                return int(norm)
        else:
            try:
                return int(text)
            except ValueError:
                names = []
        raise ModelError(
            f"observation '{symbol}': '{text}' is not a value of "
            f"'{self.model.grounding.key_name(self.model, key)}'",
            None,
            did_you_mean(text, names) or f"expected one of {names}",
        )

    def _digits(self, c: ObsCoding, obs_id: int) -> list[int]:
        out = []
        for n in reversed(c.radix):
            out.append(obs_id % n)
            obs_id //= n
        return [d + lo for d, lo in zip(reversed(out), c.low, strict=True)]

    def _encode(self, c: ObsCoding, values: list[int]) -> int:
        if c.hashed:
            return obs_hash(values)
        oid = 0
        for v, n, lo in zip(values, c.radix, c.low, strict=True):
            oid = oid * n + (v - lo)
        return oid

    def _symbol(self, c: ObsCoding, values: list[int]) -> str:
        if not c.keys:
            return NO_OBS
        if c.short:
            return self._value_name(c.keys[0], values[0])
        g = self.model.grounding
        return ";".join(
            f"{g.key_name(self.model, k)}={self._value_name(k, v)}"
            for k, v in zip(c.keys, values, strict=True)
        )

    def obs_symbol(self, action_index: int, obs_id: int) -> str:
        """The symbol of an observation id (``success``, ``obs(x)=true;...``, ``invalid``)."""
        if obs_id == INVALID_OBS:
            return INVALID
        c = self.coding(action_index)
        if not c.keys:
            return NO_OBS
        if c.hashed:
            raise ModelError(
                f"action '{self.action_names[action_index]}' has hashed "
                "observation ids (too many or unbounded observation values); "
                "they cannot be decoded to symbols"
            )
        return self._symbol(c, self._digits(c, int(obs_id)))

    def obs_id(self, action_index: int, symbol: str) -> int:
        """The id of an observation symbol (inverse of ``obs_symbol``; works when hashed)."""
        symbol = symbol.strip()
        if _norm(symbol) in (INVALID, "invalid_action"):
            return INVALID_OBS
        c = self.coding(action_index)
        if not c.keys:
            if symbol in (NO_OBS, ""):
                return 0
            raise ModelError(
                f"action '{self.action_names[action_index]}' observes nothing; "
                f"got observation '{symbol}'",
                None,
                f"expected '{NO_OBS}'",
            )
        if c.short:
            return self._encode(c, [self._value_of(c.keys[0], symbol, symbol)])
        g = self.model.grounding
        names = {g.key_name(self.model, k): k for k in c.keys}
        given: dict[GroundKey, int] = {}
        for part in symbol.split(";"):
            if not part.strip():
                continue
            if "=" not in part:
                raise ModelError(
                    f"observation '{symbol}': expected name(args)=value pairs joined by ';'"
                )
            name, val = (x.strip() for x in part.split("=", 1))
            if name not in names:
                raise ModelError(
                    f"observation '{symbol}': '{name}' is not observed by "
                    f"'{self.action_names[action_index]}'",
                    None,
                    did_you_mean(name, names),
                )
            given[names[name]] = self._value_of(names[name], val, symbol)
        missing = [n for n, k in names.items() if k not in given]
        if missing:
            raise ModelError(f"observation '{symbol}' lacks a value for {', '.join(missing)}")
        return self._encode(c, [given[k] for k in c.keys])

    def observation_symbols(self, action_index: int) -> list[str]:
        """Every symbol the action can report (besides ``invalid``), in id order."""
        c = self.coding(action_index)
        if not c.keys:
            return [NO_OBS]
        if c.hashed or math_prod(c.radix) > MAX_SYMBOLS:
            raise ModelError(
                f"action '{self.action_names[action_index]}' has too many "
                "observation values to list"
            )
        ranges = [range(lo, lo + n) for n, lo in zip(c.radix, c.low, strict=True)]
        return [self._symbol(c, list(v)) for v in itertools.product(*ranges)]

    def obs_from_tuple(self, action_index: int, obs: tuple | str) -> int:
        """The id of an interpreter observation (full layout tuple or ``INVALID``)."""
        if obs == INVALID:
            return INVALID_OBS
        c = self.coding(action_index)
        pos = self.model.grounding.observ.index
        return self._encode(c, [int(obs[pos[k]]) for k in c.keys])  # type: ignore[index]


def _norm(text: str) -> str:
    return text.strip().lstrip("@").lower().replace(" ", "_").replace("-", "_")


def math_prod(xs: tuple[int, ...]) -> int:
    out = 1
    for x in xs:
        out *= x
    return out


def compile_model(
    model: Model,
    cache_dir: str | os.PathLike[str] | None = None,
    sparse: bool = True,
    fast: bool = True,
) -> CompiledModel:
    """Generate (or find in the disk cache) and load the numba simulator of ``model``.

    ``cache_dir`` defaults to ``$ROSPOMDP_CACHE`` or ``~/.cache/rospomdp/compiled``.
    ``sparse=False`` generates the dense reference loops for constant-guarded aggregates
    (for differential tests; a separate cache entry). ``fast=False`` generates the plain
    sampling code (every draw in place, no fastmath; the reference for the fast form's tests).
    """
    t0 = time.perf_counter()
    root = cache_root(cache_dir)
    tag = ("" if sparse else ":dense") + ("" if fast else ":plain")
    key = hashlib.sha256(f"{model.content_hash}:{generator_hash()}{tag}".encode()).hexdigest()[:20]
    path = module_path(root, f"rospomdp_{key}")
    g = model.grounding
    codings: list[ObsCoding] = []
    per_schema: dict[str, int] = {}
    for a in model.actions.values():
        c = obs_coding(model, a)
        per_schema[a.name] = len(codings)
        codings.append(c)
    generated = False
    n_branches = len({ga.schema for ga in g.actions})
    with compiling(f"model {model.name} (step, {n_branches} branch{'es' * (n_branches != 1)})"):
        if path.exists():
            os.utime(path)  # recently used (``prune_cache`` keeps these)
        else:
            text = generate(model, sparse, fast)
            generated = write_if_absent(path, text)
            log.info("generated %s for model %s", path.name, model.name)
        try:
            mod = import_module(path)  # numba compiles (or loads) step/legal/init here
        except NumbaError as ex:  # generated code numba rejects: a compiler bug, not the user's
            first = str(ex).strip().splitlines()[0] if str(ex).strip() else type(ex).__name__
            raise ModelError(
                f"internal error: the code generated for model '{model.name}' does "
                f"not compile ({first}); please report it with {path}"
            ) from ex
    if getattr(mod, "MODEL_HASH", None) != model.content_hash:
        raise ModelError(
            f"compiled module {path} belongs to another model (hash collision?); delete it"
        )
    hits = sum(sum(fn.stats.cache_hits.values()) for fn in (mod.step, mod.legal, mod.init))
    dt = time.perf_counter() - t0
    log.info(
        "loaded %s in %.2f s (generated=%s, numba cache hits=%d)", path.name, dt, generated, hits
    )
    return CompiledModel(
        model=model,
        module=mod,
        step=mod.step,
        legal=mod.legal,
        init=mod.init,
        n_actions=len(g.actions),
        state_size=g.state.size,
        action_names=tuple(a.name for a in g.actions),
        ground_actions=g.actions,
        discount=float(model.discount),
        horizon=int(model.horizon),
        invalid_penalty=float(model.invalid_penalty),
        model_hash=model.content_hash,
        path=str(path),
        generated=generated,
        cache_hits=hits,
        load_seconds=dt,
        _codings=tuple(codings),
        _action_coding=tuple(per_schema[a.schema] for a in g.actions),
    )
