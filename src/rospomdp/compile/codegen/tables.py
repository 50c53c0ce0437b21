"""Module-level constant arrays of a generated module (non-fluent values, tabulated constant
aggregates, reciprocals, sparse index lists, bit masks) and the generation-time evaluator of
state-free expressions that fills them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rospomdp.compile.codegen.emit import float_array, int_array
from rospomdp.model.expr import (
    Action,
    Agg,
    Bernoulli,
    Const,
    Discrete,
    Expr,
    Fluent,
    If,
    Normal,
    Obj,
    Op,
    Uniform,
    Var,
    by_node,
)
from rospomdp.model.pomdp import FluentDef, Model
from rospomdp.model.simplify import AGG_VALUE, apply_op

#: what ``const_value`` raises for an expression it cannot evaluate at generation time
NOT_CONSTANT = (TypeError, ValueError, ZeroDivisionError, OverflowError)


class ConstTables:
    """The named constant arrays of one module, each distinct array text stored once."""

    def __init__(self, model: Model) -> None:
        self.m = model
        self.arrays: dict[str, str] = {}  # name -> array text
        self.nonfluents: dict[str, str] = {}  # non-fluent name -> table name

    def intern(self, stem: str, text: str) -> str:
        """The module constant holding array ``text`` (a new ``STEM_k`` if none holds it)."""
        name = next((k for k, t in self.arrays.items() if t == text), None) or self.fresh(stem)
        self.arrays[name] = text
        return name

    def fresh(self, stem: str) -> str:
        """A fresh module-constant name ``STEM_k`` (numbered per stem)."""
        return f"{stem}_{sum(k.startswith(stem + '_') for k in self.arrays)}"

    def nonfluent(self, f: FluentDef) -> str:
        """The table name of non-fluent ``f`` (its ground values, row-major)."""
        if f.name not in self.nonfluents:
            self.nonfluents[f.name] = f"NF_{len(self.nonfluents)}"
        return self.nonfluents[f.name]

    def nonfluent_array(self, f: FluentDef) -> str:
        vals = []
        for args in self.m.ground_args(f.params):
            v = self.m.nonfluent_values.get((f.name, tuple(args)), f.default)
            if isinstance(v, str):
                v = self.m.types[f.range].index(v)
            vals.append(v)
        if f.range == "real":
            return float_array(vals)
        return int_array([int(v) for v in vals])

    def lines(self) -> list[str]:
        """The module's assignments: non-fluent tables first, then the others."""
        out = [
            f"{tab} = {self.nonfluent_array(self.m.fluents[name])}  # {name}"
            for name, tab in self.nonfluents.items()
        ]
        out.extend(f"{tab} = {text}" for tab, text in self.arrays.items())
        return out


def const_value(model: Model, e: Expr, b: dict[str, int]) -> Any:
    """The value of a state-free, deterministic expression under variable bindings ``b``
    (raises one of ``NOT_CONSTANT`` when it has no value at generation time)."""
    return _VALUE[type(e)](model, e, b)


def _fluent_value(model: Model, e: Fluent, b: dict[str, int]) -> Any:
    f = model.fluents[e.name]
    key = (e.name, tuple(int(const_value(model, a, b)) for a in e.args))
    return model.nonfluent_values.get(key, f.default)


def _agg_value(model: Model, e: Agg, b: dict[str, int]) -> Any:
    names = [v for v, _ in e.vars]
    vals = [
        const_value(model, e.body, {**b, **dict(zip(names, combo, strict=True))})
        for combo in model.ground_args(tuple(ty for _, ty in e.vars))
    ]
    fn = AGG_VALUE.get(e.op)
    if fn is None:
        raise TypeError(f"aggregate '{e.op}'")
    return fn(vals)


def _no_value(model: Model, e: Expr, b: dict[str, int]) -> Any:
    raise TypeError(type(e).__name__)


_VALUE: dict[type[Expr], Callable[[Model, Any, dict[str, int]], Any]] = by_node(
    "codegen constants",
    {
        Const: lambda m, e, b: e.value,
        Var: lambda m, e, b: b[e.name],
        Obj: lambda m, e, b: m.types[e.type].index(e.name),
        Fluent: _fluent_value,
        Action: _no_value,
        Op: lambda m, e, b: apply_op(e.op, [const_value(m, a, b) for a in e.args]),
        If: lambda m, e, b: const_value(m, e.then if const_value(m, e.cond, b) else e.else_, b),
        Agg: _agg_value,
        Bernoulli: _no_value,
        Discrete: _no_value,
        Normal: _no_value,
        Uniform: _no_value,
    },
)


def const_fn(model: Model, e: Expr) -> Callable[[dict[str, int]], Any]:
    """``const_value(model, e, b)`` as a function of ``b``, built once: the same values and
    the same exceptions at the same points, without walking ``e`` again for every binding
    (a guard evaluated over every tuple of an aggregate was most of the generator's time)."""
    if isinstance(e, Const):
        value = e.value
        return lambda b: value
    if isinstance(e, Var):
        name = e.name
        return lambda b: b[name]
    if isinstance(e, Obj):
        try:
            value = model.types[e.type].index(e.name)
        except Exception:  # raised where it is evaluated, as ``const_value`` does
            return lambda b: const_value(model, e, b)
        return lambda b: value
    if not isinstance(e, (Fluent, Op, If)):  # aggregates (rare in guards) and the rest
        return lambda b: const_value(model, e, b)
    if isinstance(e, Fluent):
        if e.name not in model.fluents:  # the KeyError where it is evaluated
            return lambda b: const_value(model, e, b)
        key, default, values = e.name, model.fluents[e.name].default, model.nonfluent_values
        args = [const_fn(model, a) for a in e.args]
        if len(args) == 1:
            (a0,) = args
            return lambda b: values.get((key, (int(a0(b)),)), default)
        if len(args) == 2:
            a0, a1 = args
            return lambda b: values.get((key, (int(a0(b)), int(a1(b)))), default)
        if len(args) == 3:
            a0, a1, a2 = args
            return lambda b: values.get((key, (int(a0(b)), int(a1(b)), int(a2(b)))), default)
        return lambda b: values.get((key, tuple(int(a(b)) for a in args)), default)
    if isinstance(e, Op):
        op, fs = e.op, [const_fn(model, a) for a in e.args]
        return lambda b: apply_op(op, [g(b) for g in fs])
    cond, then, else_ = const_fn(model, e.cond), const_fn(model, e.then), const_fn(model, e.else_)
    return lambda b: then(b) if cond(b) else else_(b)
