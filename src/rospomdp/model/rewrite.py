"""Generic rewriting of IR trees: rebuild a node from new children, transform top-down,
prime state fluents, substitute variables, find free variables. Every layer that transforms
expressions uses these, so a new IR node needs teaching in one place only (``rebuild`` and
``Expr.children``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping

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
)


def rebuild(e: Expr, f: Callable[[Expr], Expr]) -> Expr:
    """``e`` with ``f`` applied to each direct child (leaves are returned as they are)."""
    if isinstance(e, Const | Var | Obj):
        return e
    if isinstance(e, Fluent):
        return Fluent(e.name, tuple(f(a) for a in e.args), e.primed, e.src)
    if isinstance(e, Action):
        return Action(e.name, tuple(f(a) for a in e.args), e.src)
    if isinstance(e, Op):
        return Op(e.op, tuple(f(a) for a in e.args), e.src)
    if isinstance(e, If):
        return If(f(e.cond), f(e.then), f(e.else_), e.src)
    if isinstance(e, Agg):
        return Agg(e.op, e.vars, f(e.body), e.src)
    if isinstance(e, Bernoulli):
        return Bernoulli(f(e.p), e.src)
    if isinstance(e, Discrete):
        return Discrete(tuple((f(v), f(p)) for v, p in e.outcomes), e.src)
    if isinstance(e, Normal):
        return Normal(f(e.mean), f(e.var), e.src)
    if isinstance(e, Uniform):
        return Uniform(f(e.low), f(e.high), e.src)
    raise TypeError(f"unknown expression node {type(e).__name__}")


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
