"""Splitting RDDL action constraints into one precondition per action schema.

RDDL states preconditions over all action fluents at once (``forall_{?r, ?l} [move(?r, ?l) =>
near(?r, ?l)]``). With one action per step, the precondition of schema ``A(?p..)`` is the
constraint with ``A(args)`` replaced by ``args == ?p..`` and every other action fluent by
``false``; the one-point rule then removes the quantifier that only ranged over the action's
arguments, so the result reads like a hand-written precondition.
"""

from __future__ import annotations

from rospomdp.model.expr import (
    FALSE,
    TRUE,
    Action,
    Agg,
    Const,
    Expr,
    Fluent,
    Op,
    Var,
    and_,
)
from rospomdp.model.rewrite import rebuild, subst


def mentions_var(e: Expr, name: str) -> bool:
    return any(isinstance(n, Var) and n.name == name for n in e.walk())


def mentions_action(e: Expr) -> bool:
    return any(isinstance(n, Action) for n in e.walk())


def mentions_state(e: Expr, nonfluents: set[str]) -> bool:
    return any(isinstance(n, Fluent) and n.name not in nonfluents for n in e.walk())


def fix_action(e: Expr, schema: str | None, params: tuple[Var, ...]) -> Expr:
    """``e`` when the one executed action is ``schema(params)`` (None: the no-op)."""
    if isinstance(e, Action):
        if e.name != schema:
            return FALSE
        conds = [Op("==", (a, p)) for a, p in zip(e.args, params, strict=True) if a != p]
        return and_(*conds)
    return rebuild(e, lambda c: fix_action(c, schema, params))


def _conjuncts(e: Expr) -> list[Expr]:
    if isinstance(e, Op) and e.op == "and":
        return [x for a in e.args for x in _conjuncts(a)]
    return [e]


def _binding(conj: list[Expr], v: str) -> tuple[int, Expr] | None:
    """An equality ``?v == X`` (X free of ?v) among ``conj``: (its index, X)."""
    for i, c in enumerate(conj):
        if isinstance(c, Op) and c.op == "==":
            a, b = c.args
            if isinstance(a, Var) and a.name == v and not mentions_var(b, v):
                return i, b
            if isinstance(b, Var) and b.name == v and not mentions_var(a, v):
                return i, a
    return None


def one_point(e: Expr) -> Expr:
    """Remove quantified variables pinned by an equality (exists/forall/sum one-point rule)."""
    e = rebuild(e, one_point)
    if not isinstance(e, Agg) or e.op not in ("exists", "forall", "sum"):
        return e
    vars_ = list(e.vars)
    body = e.body
    changed = True
    while changed and vars_:
        changed = False
        for v, _t in list(vars_):
            if e.op == "exists":
                conj = _conjuncts(body)
                hit = _binding(conj, v)
                if hit is None:
                    continue
                i, x = hit
                body = and_(*(subst(c, {v: x}) for j, c in enumerate(conj) if j != i))
            elif e.op == "forall":
                if not (isinstance(body, Op) and body.op == "=>"):
                    continue
                conj = _conjuncts(body.args[0])
                hit = _binding(conj, v)
                if hit is None:
                    continue
                i, x = hit
                guard = and_(*(subst(c, {v: x}) for j, c in enumerate(conj) if j != i))
                rest = subst(body.args[1], {v: x})
                body = rest if guard == TRUE else Op("=>", (guard, rest))
            else:  # sum of a product with an equality factor
                factors = list(body.args) if isinstance(body, Op) and body.op == "*" else [body]
                found = None
                for k, fac in enumerate(factors):
                    conj = _conjuncts(fac)
                    hit = _binding(conj, v)
                    if hit is not None:
                        found = (k, conj, hit)
                        break
                if found is None:
                    continue
                k, conj, (i, x) = found
                rest_c = and_(*(c for j, c in enumerate(conj) if j != i))
                new = [subst(f, {v: x}) for j, f in enumerate(factors) if j != k]
                if rest_c != TRUE:
                    new.append(subst(rest_c, {v: x}))
                body = Const(1) if not new else new[0] if len(new) == 1 else Op("*", tuple(new))
            vars_.remove((v, _t))
            changed = True
    if not vars_:
        return body
    return Agg(e.op, tuple(vars_), body, e.src)
