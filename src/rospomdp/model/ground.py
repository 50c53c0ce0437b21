"""The ground view of a model: state layout, ground actions (pruned), observation layout.

Solvers see only this view: a state is a fixed-length vector of ints (bool 0/1, int, enum or
object index) in ``StateLayout`` order, an action is an int, an observation an int id.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from rospomdp.model.expr import FALSE
from rospomdp.model.simplify import partial_eval

if TYPE_CHECKING:  # the model's classes; pomdp.py imports this module's names
    from rospomdp.model.pomdp import FluentDef, Model

#: A ground fluent: (fluent name, object indices of its arguments).
GroundKey = tuple[str, tuple[int, ...]]

#: The observation of an invalid action (precondition false in the true state).
INVALID = "invalid"

#: Observation id of an invalid action in every compiled model.
INVALID_OBS = -1


@dataclass(frozen=True)
class GroundAction:
    index: int
    schema: str
    args: tuple[int, ...]  # object indices
    arg_names: tuple[str, ...]

    @property
    def name(self) -> str:
        return f"{self.schema}({','.join(self.arg_names)})" if self.arg_names else self.schema


@dataclass(frozen=True)
class Layout:
    """Ground fluents of one kind in a fixed order, with each schema's base offset."""

    keys: tuple[GroundKey, ...]
    base: dict[str, int]
    index: dict[GroundKey, int]

    @property
    def size(self) -> int:
        return len(self.keys)


def _layout(model: Model, defs: list[FluentDef]) -> Layout:
    keys: list[GroundKey] = []
    base: dict[str, int] = {}
    for f in defs:
        base[f.name] = len(keys)
        keys.extend((f.name, args) for args in model.ground_args(f.params))
    return Layout(tuple(keys), base, {k: i for i, k in enumerate(keys)})


@dataclass(frozen=True)
class Grounding:
    state: Layout
    observ: Layout
    actions: tuple[GroundAction, ...]
    n_actions_unpruned: int
    #: number of values of each observation fluent (None: unbounded int/real)
    observ_sizes: tuple[int | None, ...]

    def action_index(self, name: str) -> int:
        for a in self.actions:
            if a.name == name:
                return a.index
        raise KeyError(name)

    def key_name(self, model: Model, key: GroundKey) -> str:
        f = model.fluents[key[0]]
        names = [model.types[t].objects[i] for t, i in zip(f.params, key[1], strict=True)]
        return f"{key[0]}({','.join(names)})" if names else key[0]

    def encode_obs(self, values: tuple) -> int:
        """Mixed-radix id of an observation vector (requires bounded observation fluents)."""
        if values == INVALID:
            return INVALID_OBS
        oid = 0
        for v, n in zip(values, self.observ_sizes, strict=True):
            if n is None:
                raise ValueError("observation fluent with unbounded range has no mixed-radix id")
            oid = oid * n + int(v)
        return oid

    def decode_obs(self, oid: int) -> tuple | str:
        if oid == INVALID_OBS:
            return INVALID
        out = []
        for n in reversed(self.observ_sizes):
            assert n is not None
            out.append(oid % n)
            oid //= n
        return tuple(reversed(out))


def value_count(model: Model, f: FluentDef) -> int | None:
    """How many values a fluent can take (None if unbounded)."""
    if f.range == "bool":
        return 2
    if f.range in model.types:
        return len(model.types[f.range].objects)
    if f.range == "int" and f.bounds is not None:
        return f.bounds[1] - f.bounds[0] + 1
    return None


def ground(model: Model) -> Grounding:
    """Enumerate ground fluents and actions; drop actions false on constants alone."""
    state = _layout(model, model.fluents_of("state"))
    observ = _layout(model, model.fluents_of("observ"))
    actions: list[GroundAction] = []
    total = 0
    for a in model.actions.values():
        types = tuple(t for _, t in a.params)
        for args in model.ground_args(types):
            total += 1
            b = {v: i for (v, _), i in zip(a.params, args, strict=True)}
            if partial_eval(a.precondition, model, b) == FALSE:
                continue
            names = tuple(model.types[t].objects[i] for t, i in zip(types, args, strict=True))
            actions.append(GroundAction(len(actions), a.name, args, names))
    sizes = tuple(value_count(model, model.fluents[k[0]]) for k in observ.keys)
    return Grounding(state, observ, tuple(actions), total, sizes)
