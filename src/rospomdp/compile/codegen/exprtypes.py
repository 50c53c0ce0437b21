"""The value type (``bool``, ``int`` or ``real``) of an expression in generated code."""

from __future__ import annotations

from rospomdp.compile.codegen.emit import COMPARE_OPS, INT_OPS, LOGIC_OPS, REAL_OPS, join_types
from rospomdp.model.expr import Agg, Bernoulli, Const, Discrete, Expr, Fluent, If, Obj, Op, Var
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
    if isinstance(e, Const):
        return const_type(e.value)
    if isinstance(e, Var | Obj):
        return "int"
    if isinstance(e, Fluent):
        return fluent_type(model.fluents[e.name])
    if isinstance(e, Op):
        if e.op in LOGIC_OPS or e.op in COMPARE_OPS:
            return "bool"
        if e.op in REAL_OPS:
            return "real"
        if e.op in INT_OPS:
            return "int"
        return "real" if any(expr_type(model, a) == "real" for a in e.args) else "int"
    if isinstance(e, If):
        return join_types(expr_type(model, e.then), expr_type(model, e.else_))
    if isinstance(e, Agg):
        if e.op in ("exists", "forall"):
            return "bool"
        t = expr_type(model, e.body)
        return "int" if t == "bool" else t
    if isinstance(e, Bernoulli):
        return "bool"
    if isinstance(e, Discrete):
        t = "bool"
        for v, _ in e.outcomes:
            t = join_types(t, expr_type(model, v))
        return t
    return "real"
