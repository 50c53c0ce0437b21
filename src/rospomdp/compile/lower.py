"""Specialise expressions per action schema and simplify them for code generation.

The compiler emits one branch per action *schema* (merged where schemas run the same
statements, ``codegen/merge``); inside it the ground action's arguments are
run-time values ``$p0, $p1, ...`` (read from ``ACT_ARGS``). ``specialise`` turns
``Action(S', ...)`` into false for every other schema and ``Action(S, args)`` into equalities
with those parameters; ``simplify`` then folds constants and non-fluents and applies the
one-point rule (``exists ?v: ?v == e ^ phi`` -> ``phi[?v := e]``), which collapses the PLP
reader's ``exists_{params}[Action(S, params) ^ ...]`` effect guards to plain conditions.
"""

from __future__ import annotations

from rospomdp.errors import ModelError
from rospomdp.model.expr import FALSE, Action, Agg, Expr, Op, Var, and_, to_text
from rospomdp.model.pomdp import ActionDef
from rospomdp.model.rewrite import free_vars, subst, transform  # noqa: F401  (re-exported)
from rospomdp.model.simplify import (  # noqa: F401  (the one folder lives in model/; re-exported)
    TypeEnv,
    _in_range_guard,
    binding_of,
    conjuncts,
    disjuncts,
    obj_type,
    simplify,
)


def param_var(k: int) -> str:
    """Name of the k-th argument of the executed ground action inside a schema branch."""
    return f"$p{k}"


def schema_env(a: ActionDef) -> dict[str, str]:
    return {param_var(k): t for k, (_, t) in enumerate(a.params)}


def freshen(e: Expr, tag: str) -> Expr:
    """Rename every aggregate-bound variable of ``e`` (``?d`` -> ``?d~tag``), so substituting
    expressions that mention outer variables of the same name cannot capture them."""

    def f(x: Expr) -> Expr | None:
        if not isinstance(x, Agg):
            return None
        ren = {v: f"{v}~{tag}" for v, _ in x.vars}
        body = subst(freshen(x.body, tag), {v: Var(n) for v, n in ren.items()})
        return Agg(x.op, tuple((ren[v], ty) for v, ty in x.vars), body, x.src)

    return transform(e, f)


def specialise(e: Expr, schema: ActionDef | None) -> Expr:
    """``e`` under "the executed action is some ground instance of ``schema``"."""
    return transform(e, lambda x: _executing(x, schema) if isinstance(x, Action) else None)


def _executing(e: Action, schema: ActionDef | None) -> Expr:
    if schema is None:
        raise ModelError(f"action fluent {to_text(e)} used where no action is executing", e.src)
    if e.name != schema.name:
        return FALSE
    if len(e.args) != len(schema.params):
        raise ModelError(
            f"{to_text(e)}: action '{e.name}' takes {len(schema.params)} "
            f"argument(s), got {len(e.args)}",
            e.src,
        )
    return and_(
        *(Op("==", (specialise(a, schema), Var(param_var(k)))) for k, a in enumerate(e.args))
    )
