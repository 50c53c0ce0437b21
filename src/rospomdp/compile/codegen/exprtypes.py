"""The value type (``bool``, ``int`` or ``real``) of an expression in generated code."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rospomdp.compile.codegen.emit import COMPARE_OPS, INT_OPS, LOGIC_OPS, REAL_OPS, join_types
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


def fluent_type(f: FluentDef) -> str:
    """Value type of a fluent: enums and bounded ints are ``int``."""
    if f.range in ("bool", "real"):
        return f.range
    return "int"


def const_type(v: object) -> str:
    return "bool" if isinstance(v, bool) else ("int" if isinstance(v, int) else "real")


def expr_type(model: Model, e: Expr) -> str:
    """Value type of ``e``: arithmetic widens to its widest operand, counting aggregates of
    bools are ``int``, draws from continuous distributions are ``real``."""
    return _TYPE[type(e)](model, e)


def _op_type(model: Model, e: Op) -> str:
    if e.op in LOGIC_OPS or e.op in COMPARE_OPS:
        return "bool"
    if e.op in REAL_OPS:
        return "real"
    if e.op in INT_OPS:
        return "int"
    return "real" if any(expr_type(model, a) == "real" for a in e.args) else "int"


def _agg_type(model: Model, e: Agg) -> str:
    if e.op in ("exists", "forall"):
        return "bool"
    t = expr_type(model, e.body)
    return "int" if t == "bool" else t


def _discrete_type(model: Model, e: Discrete) -> str:
    t = "bool"
    for v, _ in e.outcomes:
        t = join_types(t, expr_type(model, v))
    return t


_TYPE: dict[type[Expr], Callable[[Model, Any], str]] = by_node(
    "codegen types",
    {
        Const: lambda m, e: const_type(e.value),
        Var: lambda m, e: "int",
        Obj: lambda m, e: "int",
        Fluent: lambda m, e: fluent_type(m.fluents[e.name]),
        Action: lambda m, e: "bool",
        Op: _op_type,
        If: lambda m, e: join_types(expr_type(m, e.then), expr_type(m, e.else_)),
        Agg: _agg_type,
        Bernoulli: lambda m, e: "bool",
        Discrete: _discrete_type,
        Normal: lambda m, e: "real",
        Uniform: lambda m, e: "real",
    },
)
