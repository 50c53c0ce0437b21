"""Specialise expressions per action schema and simplify them for code generation.

The compiler emits one branch per action *schema*; inside it the ground action's arguments are
run-time values ``$p0, $p1, ...`` (read from ``ACT_ARGS``). ``specialise`` turns
``Action(S', ...)`` into false for every other schema and ``Action(S, args)`` into equalities
with those parameters; ``simplify`` then folds constants and non-fluents and applies the
one-point rule (``exists ?v: ?v == e ^ phi`` -> ``phi[?v := e]``), which collapses the PLP
reader's ``exists_{params}[Action(S, params) ^ ...]`` effect guards to plain conditions.
"""

from __future__ import annotations

from rospomdp.errors import ModelError
from rospomdp.model.expr import (
    FALSE,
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
    to_text,
)
from rospomdp.model.pomdp import ActionDef
from rospomdp.model.rewrite import free_vars, subst  # noqa: F401  (re-exported)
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
    if isinstance(e, Agg):
        ren = {v: f"{v}~{tag}" for v, _ in e.vars}
        body = subst(freshen(e.body, tag), {v: Var(n) for v, n in ren.items()})
        return Agg(e.op, tuple((ren[v], ty) for v, ty in e.vars), body, e.src)
    if isinstance(e, Var | Const | Obj):
        return e
    if isinstance(e, Fluent):
        return Fluent(e.name, tuple(freshen(a, tag) for a in e.args), e.primed, e.src)
    if isinstance(e, Action):
        return Action(e.name, tuple(freshen(a, tag) for a in e.args), e.src)
    if isinstance(e, Op):
        return Op(e.op, tuple(freshen(a, tag) for a in e.args), e.src)
    if isinstance(e, If):
        return If(freshen(e.cond, tag), freshen(e.then, tag), freshen(e.else_, tag), e.src)
    if isinstance(e, Bernoulli):
        return Bernoulli(freshen(e.p, tag), e.src)
    if isinstance(e, Discrete):
        return Discrete(tuple((freshen(v, tag), freshen(p, tag)) for v, p in e.outcomes), e.src)
    if isinstance(e, Normal):
        return Normal(freshen(e.mean, tag), freshen(e.var, tag), e.src)
    if isinstance(e, Uniform):
        return Uniform(freshen(e.low, tag), freshen(e.high, tag), e.src)
    raise ModelError(
        f"cannot compile expression node {type(e).__name__}: {to_text(e)}", getattr(e, "src", None)
    )


def specialise(e: Expr, schema: ActionDef | None) -> Expr:
    """``e`` under "the executed action is some ground instance of ``schema``"."""
    if isinstance(e, Action):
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
    if isinstance(e, Var | Const | Obj):
        return e
    if isinstance(e, Fluent):
        return Fluent(e.name, tuple(specialise(a, schema) for a in e.args), e.primed, e.src)
    if isinstance(e, Op):
        return Op(e.op, tuple(specialise(a, schema) for a in e.args), e.src)
    if isinstance(e, If):
        return If(
            specialise(e.cond, schema),
            specialise(e.then, schema),
            specialise(e.else_, schema),
            e.src,
        )
    if isinstance(e, Agg):
        return Agg(e.op, e.vars, specialise(e.body, schema), e.src)
    if isinstance(e, Bernoulli):
        return Bernoulli(specialise(e.p, schema), e.src)
    if isinstance(e, Discrete):
        return Discrete(
            tuple((specialise(v, schema), specialise(p, schema)) for v, p in e.outcomes), e.src
        )
    if isinstance(e, Normal):
        return Normal(specialise(e.mean, schema), specialise(e.var, schema), e.src)
    if isinstance(e, Uniform):
        return Uniform(specialise(e.low, schema), specialise(e.high, schema), e.src)
    raise ModelError(
        f"cannot compile expression node {type(e).__name__}: {to_text(e)}", getattr(e, "src", None)
    )
