"""Partial evaluation: substitute known values (bound variables, non-fluents) and fold.

Used to prune ground actions whose precondition is false on constants alone, and by the
compiler to specialise expressions per action. The result means the same as the input for
every state; it only has fewer nodes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

from rospomdp.model.expr import (
    FALSE,
    TRUE,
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
    and_,
    not_,
    or_,
)

if TYPE_CHECKING:
    from rospomdp.model.pomdp import Model


def apply_op(op: str, vals: list) -> bool | int | float:
    """The value of ``Op(op, vals)`` on plain values (shared by every evaluator)."""
    if op == "and":
        return all(vals)
    if op == "or":
        return any(vals)
    if op == "not":
        return not vals[0]
    if op == "=>":
        return (not vals[0]) or bool(vals[1])
    if op == "<=>":
        return bool(vals[0]) == bool(vals[1])
    if op == "==":
        return vals[0] == vals[1]
    if op == "!=":
        return vals[0] != vals[1]
    if op == "<":
        return vals[0] < vals[1]
    if op == "<=":
        return vals[0] <= vals[1]
    if op == ">":
        return vals[0] > vals[1]
    if op == ">=":
        return vals[0] >= vals[1]
    if op == "+":
        return sum(vals[1:], vals[0])
    if op == "-":
        return vals[0] - vals[1]
    if op == "*":
        r = vals[0]
        for v in vals[1:]:
            r = r * v
        return r
    if op == "/":
        return vals[0] / vals[1]
    if op == "neg":
        return -vals[0]
    if op == "min":
        return min(vals[0], vals[1])
    if op == "max":
        return max(vals[0], vals[1])
    if op == "abs":
        return abs(vals[0])
    if op == "sgn":
        return (vals[0] > 0) - (vals[0] < 0)
    if op == "floor":
        return math.floor(vals[0])
    if op == "ceil":
        return math.ceil(vals[0])
    if op == "round":
        return round(vals[0])
    if op == "exp":
        return math.exp(vals[0])
    if op == "ln":
        return math.log(vals[0])
    if op == "sqrt":
        return math.sqrt(vals[0])
    if op == "pow":
        return vals[0] ** vals[1]
    if op == "mod":
        return vals[0] % vals[1]
    if op == "div":
        return vals[0] // vals[1]
    raise ValueError(f"unknown operator {op!r}")


def partial_eval(
    e: Expr,
    model: Model,
    bindings: Mapping[str, int],
    action: tuple[str, tuple[int, ...]] | None = None,
) -> Expr:
    """Substitute ``bindings`` (variable -> object index), non-fluent values and, if given, the
    executed ground ``action``; fold constants. Quantifiers over finite types are expanded only
    when their body folds to a constant for every value (so the result stays small)."""

    def pe(x: Expr, b: Mapping[str, int]) -> Expr:
        if isinstance(x, Const):
            return x
        if isinstance(x, Var):
            return Const(b[x.name]) if x.name in b else x
        if isinstance(x, Obj):
            return Const(model.types[x.type].index(x.name))
        if isinstance(x, Fluent):
            args = tuple(pe(a, b) for a in x.args)
            f = model.fluents.get(x.name)
            if f is not None and f.kind == "nonfluent" and all(isinstance(a, Const) for a in args):
                key = (x.name, tuple(int(a.value) for a in args))  # type: ignore[union-attr]
                return Const(model.nonfluent_values.get(key, f.default))
            return Fluent(x.name, args, x.primed, x.src)
        if isinstance(x, Action):
            args = tuple(pe(a, b) for a in x.args)
            if action is None:
                return Action(x.name, args, x.src)
            if x.name != action[0]:
                return FALSE
            conds = []
            for a, v in zip(args, action[1], strict=True):
                if isinstance(a, Const):
                    if a.value != v:
                        return FALSE
                else:
                    conds.append(Op("==", (a, Const(v))))
            return and_(*conds)
        if isinstance(x, Op):
            args = [pe(a, b) for a in x.args]
            if x.op == "and":
                return and_(*args)
            if x.op == "or":
                return or_(*args)
            if x.op == "not":
                return not_(args[0])
            if all(isinstance(a, Const) for a in args):
                return Const(apply_op(x.op, [a.value for a in args]))  # type: ignore[union-attr]
            if x.op == "=>":
                if args[0] == FALSE or args[1] == TRUE:
                    return TRUE
                if args[0] == TRUE:
                    return args[1]
            return Op(x.op, tuple(args), x.src)
        if isinstance(x, If):
            c = pe(x.cond, b)
            if c == TRUE:
                return pe(x.then, b)
            if c == FALSE:
                return pe(x.else_, b)
            return If(c, pe(x.then, b), pe(x.else_, b), x.src)
        if isinstance(x, Agg):
            body = pe(x.body, b)
            if isinstance(body, Const):
                n = 1
                for _, t in x.vars:
                    n *= len(model.types[t].objects)
                if x.op == "exists":
                    return Const(bool(body.value) and n > 0)
                if x.op == "forall":
                    return Const(bool(body.value) or n == 0)
                if x.op == "sum":
                    return Const(body.value * n)
            if x.op in ("exists", "forall"):
                # expand when every instance folds to a constant
                vals = []
                for combo in model.ground_args(tuple(t for _, t in x.vars)):
                    nb = dict(b)
                    nb.update({v: i for (v, _), i in zip(x.vars, combo, strict=True)})
                    r = pe(x.body, nb)
                    if not isinstance(r, Const):
                        return Agg(x.op, x.vars, body, x.src)
                    vals.append(bool(r.value))
                return Const(any(vals) if x.op == "exists" else all(vals))
            return Agg(x.op, x.vars, body, x.src)
        if isinstance(x, Bernoulli):
            p = pe(x.p, b)
            if isinstance(p, Const) and p.value in (0, 1):
                return Const(bool(p.value))
            return Bernoulli(p, x.src)
        if isinstance(x, Discrete):
            return Discrete(tuple((pe(v, b), pe(p, b)) for v, p in x.outcomes), x.src)
        if isinstance(x, Normal):
            return Normal(pe(x.mean, b), pe(x.var, b), x.src)
        if isinstance(x, Uniform):
            return Uniform(pe(x.low, b), pe(x.high, b), x.src)
        raise TypeError(f"unknown expression node {type(x).__name__}")

    return pe(e, dict(bindings))
