"""Generic rewriting of IR trees: rebuild a node from new children, transform top-down,
prime state fluents, substitute variables, find free variables. Every layer that transforms
expressions uses these, so a new IR node needs teaching in one place only (its entry in
``rebuild``'s table and ``Expr.children``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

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


def rebuild(e: Expr, f: Callable[[Expr], Expr]) -> Expr:
    """``e`` with ``f`` applied to each direct child (leaves are returned as they are)."""
    return _REBUILD[type(e)](e, f)


def _leaf(e: Expr, f: Callable[[Expr], Expr]) -> Expr:
    return e


_REBUILD: dict[type[Expr], Callable[[Any, Callable[[Expr], Expr]], Expr]] = by_node(
    "rebuild",
    {
        Const: _leaf,
        Var: _leaf,
        Obj: _leaf,
        Fluent: lambda e, f: Fluent(e.name, tuple(f(a) for a in e.args), e.primed, e.src),
        Action: lambda e, f: Action(e.name, tuple(f(a) for a in e.args), e.src),
        Op: lambda e, f: Op(e.op, tuple(f(a) for a in e.args), e.src),
        If: lambda e, f: If(f(e.cond), f(e.then), f(e.else_), e.src),
        Agg: lambda e, f: Agg(e.op, e.vars, f(e.body), e.src),
        Bernoulli: lambda e, f: Bernoulli(f(e.p), e.src),
        Discrete: lambda e, f: Discrete(tuple((f(v), f(p)) for v, p in e.outcomes), e.src),
        Normal: lambda e, f: Normal(f(e.mean), f(e.var), e.src),
        Uniform: lambda e, f: Uniform(f(e.low), f(e.high), e.src),
    },
)


def subst(e: Expr, m: Mapping[str, Expr]) -> Expr:
    """Replace free variables by expressions (an aggregate shadows its own variables)."""
    if not m:
        return e
    if isinstance(e, Var):
        return m.get(e.name, e)
    if isinstance(e, Agg):
        bound = {n for n, _ in e.vars}
        inner = {k: v for k, v in m.items() if k not in bound}
        return Agg(e.op, e.vars, subst(e.body, inner), e.src)
    return rebuild(e, lambda c: subst(c, m))


def transform(e: Expr, f: Callable[[Expr], Expr | None]) -> Expr:
    """Top-down rewrite: where ``f(node)`` returns an expression it replaces the node (and is
    not descended into); where it returns None the node is rebuilt from transformed children."""
    out = f(e)
    if out is not None:
        return out
    return rebuild(e, lambda c: transform(c, f))


def prime(e: Expr, is_state: Callable[[Fluent], bool] = lambda node: True) -> Expr:
    """``e`` reading the next state: every unprimed fluent that ``is_state`` accepts becomes
    primed (RDDL ``f'``), its arguments too. The one priming function of readers and writer."""

    def f(x: Expr) -> Expr | None:
        if isinstance(x, Fluent) and not x.primed and is_state(x):
            return Fluent(x.name, tuple(prime(a, is_state) for a in x.args), True, x.src)
        return None

    return transform(e, f)


def free_vars(e: Expr) -> set[str]:
    """Variables of ``e`` not bound by an aggregate inside it."""
    if isinstance(e, Var):
        return {e.name}
    if isinstance(e, Agg):
        return free_vars(e.body) - {v for v, _ in e.vars}
    out: set[str] = set()
    for c in e.children():
        out |= free_vars(c)
    return out
