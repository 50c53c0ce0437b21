"""Observation ids: how one action schema's observation becomes an int, shared by the generated
code and the Python-side decoder (``CompiledModel.obs_symbol`` / ``obs_id``)."""

from __future__ import annotations

from dataclasses import dataclass

from rospomdp.errors import ModelError, did_you_mean
from rospomdp.model.ground import value_count
from rospomdp.model.pomdp import ActionDef, GroundKey, Model

#: Observation ids are mixed radix while the product of radices stays below this.
RADIX_LIMIT = 1 << 62
FNV_PRIME = 0x100000001B3
FNV_OFFSET = 0x4BF29CE484222325  # < 2**63 (numba: uint64 literals turn float)


def obs_hash(values: list[int]) -> int:
    """The 63-bit hash id of an observation vector (same arithmetic as the generated code)."""
    h = FNV_OFFSET
    for v in values:
        h = ((h ^ (int(v) & 0xFFFFFFFFFFFFFFFF)) * FNV_PRIME) & 0xFFFFFFFFFFFFFFFF
    return h >> 1


@dataclass(frozen=True)
class ObsCoding:
    """How one action schema's observation becomes an int id.

    ``keys`` are the observed ground observation fluents in layout order; ``radix``/``low``
    give each one's value count and lowest value. ``hashed`` ids are ``obs_hash`` of the
    values (used when the radix product would not fit in 62 bits or a fluent is unbounded):
    they can be computed from a symbol but not decoded back without a side table.
    """

    keys: tuple[GroundKey, ...]
    fluents: tuple[str, ...]
    radix: tuple[int, ...]
    low: tuple[int, ...]
    hashed: bool
    short: bool  # a single ground fluent named by ``observes``: symbol = its value's name


def obs_coding(model: Model, a: ActionDef) -> ObsCoding:
    obs_defs = model.fluents_of("observ")
    names = [f.name for f in obs_defs]
    if a.observes is None:
        chosen = names
    else:
        for nm in a.observes:
            if nm not in names:
                raise ModelError(
                    f"action '{a.name}' observes '{nm}', which is not an observation fluent",
                    a.src,
                    did_you_mean(nm, names),
                )
        chosen = [n for n in names if n in a.observes]
    keys = tuple(k for k in model.grounding.observ.keys if k[0] in chosen)
    radix: list[int] = []
    low: list[int] = []
    hashed = False
    total = 1
    for k in keys:
        f = model.fluents[k[0]]
        if f.range == "real":
            raise ModelError(
                f"observation fluent '{f.name}' is real-valued: a compiled model "
                "needs discrete observations",
                f.src,
            )
        n = value_count(model, f)
        lo = f.bounds[0] if (f.range == "int" and f.bounds is not None) else 0
        if n is None:
            hashed = True
            n = 0
        radix.append(n)
        low.append(lo)
        total *= max(n, 1)
    if total >= RADIX_LIMIT:
        hashed = True
    short = a.observes is not None and len(keys) == 1
    return ObsCoding(keys, tuple(chosen), tuple(radix), tuple(low), hashed, short)
