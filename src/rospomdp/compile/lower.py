"""Specialise expressions per action schema and simplify them for code generation.

The compiler emits one branch per action *schema*; inside it the ground action's arguments are
run-time values ``$p0, $p1, ...`` (read from ``ACT_ARGS``). ``specialise`` turns
``Action(S', ...)`` into false for every other schema and ``Action(S, args)`` into equalities
with those parameters; ``simplify`` then folds constants and non-fluents and applies the
one-point rule (``exists ?v: ?v == e ^ phi`` -> ``phi[?v := e]``), which collapses the PLP
reader's ``exists_{params}[Action(S, params) ^ ...]`` effect guards to plain conditions.
"""

from __future__ import annotations

from collections.abc import Mapping

from rospomdp.errors import ModelError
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
    is_stochastic,
    not_,
    or_,
    to_text,
)
from rospomdp.model.pomdp import ActionDef, Model
from rospomdp.model.rewrite import free_vars, subst  # noqa: F401  (re-exported)
from rospomdp.model.simplify import apply_op

#: Type environment: variable name -> object/enum type name.
TypeEnv = Mapping[str, str]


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


def conjuncts(e: Expr) -> list[Expr]:
    if isinstance(e, Op) and e.op == "and":
        out: list[Expr] = []
        for a in e.args:
            out.extend(conjuncts(a))
        return out
    return [] if e == TRUE else [e]


def disjuncts(e: Expr) -> list[Expr]:
    if isinstance(e, Op) and e.op == "or":
        out: list[Expr] = []
        for a in e.args:
            out.extend(disjuncts(a))
        return out
    return [] if e == FALSE else [e]


def obj_type(e: Expr, model: Model, tenv: TypeEnv) -> str | None:
    """The object/enum type whose index ``e`` evaluates to, if statically known."""
    if isinstance(e, Var):
        return tenv.get(e.name)
    if isinstance(e, Fluent):
        f = model.fluents.get(e.name)
        if f is not None and f.range in model.types:
            return f.range
    return None


def _in_range_guard(e: Expr, type_name: str, model: Model, tenv: TypeEnv) -> Expr:
    """A condition that ``e`` is a valid index of ``type_name`` (TRUE when it surely is)."""
    n = len(model.types[type_name].objects)
    if isinstance(e, Const):
        return TRUE if 0 <= int(e.value) < n else FALSE
    if obj_type(e, model, tenv) == type_name:
        return TRUE
    return and_(Op("<=", (Const(0), e)), Op("<", (e, Const(n))))


def binding_of(c: Expr, var: str) -> Expr | None:
    """If ``c`` is ``?var == e`` (either side) with ``e`` free of ``?var``, return ``e``."""
    if isinstance(c, Op) and c.op == "==":
        a, b = c.args
        if isinstance(a, Var) and a.name == var and var not in free_vars(b):
            return b
        if isinstance(b, Var) and b.name == var and var not in free_vars(a):
            return a
    return None


def _is_neg_binding(c: Expr, var: str) -> Expr | None:
    """``?var != e`` or ``~(?var == e)`` -> ``e``."""
    if isinstance(c, Op) and c.op == "!=":
        return binding_of(Op("==", c.args), var)
    if isinstance(c, Op) and c.op == "not":
        return binding_of(c.args[0], var)
    return None


def simplify(e: Expr, model: Model, tenv: TypeEnv) -> Expr:
    """Fold constants and non-fluents, flatten logic, apply the one-point rule."""

    def s(x: Expr, te: TypeEnv) -> Expr:
        if isinstance(x, Const | Var):
            return x
        if isinstance(x, Obj):
            td = model.types.get(x.type)
            if td is None or x.name not in td.objects:
                raise ModelError(f"unknown object {to_text(x)} of type '{x.type}'", x.src)
            return Const(td.index(x.name))
        if isinstance(x, Fluent):
            fargs = tuple(s(a, te) for a in x.args)
            fd = model.fluents.get(x.name)
            if fd is None:
                raise ModelError(f"undefined fluent '{x.name}' in {to_text(x)}", x.src)
            if fd.kind == "nonfluent" and all(isinstance(a, Const) for a in fargs):
                key = (x.name, tuple(int(a.value) for a in fargs))  # type: ignore[attr-defined]
                return Const(model.nonfluent_values.get(key, fd.default))
            return Fluent(x.name, fargs, x.primed, x.src)
        if isinstance(x, Action):
            raise ModelError(f"action fluent {to_text(x)} left after specialisation", x.src)
        if isinstance(x, Op):
            args = [s(a, te) for a in x.args]
            if x.op == "and":
                flat = [c for a in args for c in conjuncts(a)]
                return and_(*_dedup(flat))
            if x.op == "or":
                flat = [c for a in args for c in disjuncts(a)]
                return or_(*_dedup(flat))
            if x.op == "not":
                a = args[0]
                if isinstance(a, Op) and a.op == "not":
                    return a.args[0]
                if isinstance(a, Op) and a.op == "==":
                    return s(Op("!=", a.args), te)
                if isinstance(a, Op) and a.op == "!=":
                    return s(Op("==", a.args), te)
                return not_(a)
            if all(isinstance(a, Const) for a in args):
                try:
                    return Const(apply_op(x.op, [a.value for a in args]))  # type: ignore
                except (ZeroDivisionError, ValueError, OverflowError):
                    return Op(x.op, tuple(args), x.src)
            if x.op in ("==", "<=", ">=") and args[0] == args[1] and not is_stochastic(args[0]):
                return TRUE
            if x.op in ("!=", "<", ">") and args[0] == args[1] and not is_stochastic(args[0]):
                return FALSE
            if x.op == "=>":
                if args[0] == FALSE or args[1] == TRUE:
                    return TRUE
                if args[0] == TRUE:
                    return args[1]
                if args[1] == FALSE:
                    return s(Op("not", (args[0],)), te)
            if x.op == "+":
                rest = [
                    a
                    for a in args
                    if not (isinstance(a, Const) and type(a.value) is int and a.value == 0)
                ]
                if len(rest) != len(args):
                    if not rest:
                        return Const(0)
                    if len(rest) == 1:
                        return rest[0]
                    args = rest
            return Op(x.op, tuple(args), x.src)
        if isinstance(x, If):
            c = s(x.cond, te)
            if c == TRUE:
                return s(x.then, te)
            if c == FALSE:
                return s(x.else_, te)
            t, f = s(x.then, te), s(x.else_, te)
            if t == f and not is_stochastic(c):
                return t
            if t == TRUE and f == FALSE:
                return c
            return If(c, t, f, x.src)
        if isinstance(x, Agg):
            inner = dict(te)
            inner.update({v: t for v, t in x.vars})
            body = s(x.body, inner)
            return _agg(x, body, inner, te)
        if isinstance(x, Bernoulli):
            p = s(x.p, te)
            if isinstance(p, Const) and float(p.value) in (0.0, 1.0):
                return Const(bool(p.value))
            return Bernoulli(p, x.src)
        if isinstance(x, Discrete):
            outs = [(s(v, te), s(p, te)) for v, p in x.outcomes]
            outs = [(v, p) for v, p in outs if not (isinstance(p, Const) and p.value == 0)]
            if len(outs) == 1:
                return outs[0][0]
            if (
                len(outs) > 1
                and all(v == outs[0][0] for v, _ in outs)
                and not is_stochastic(outs[0][0])
            ):
                return outs[0][0]
            return Discrete(tuple(outs), x.src)
        if isinstance(x, Normal):
            return Normal(s(x.mean, te), s(x.var, te), x.src)
        if isinstance(x, Uniform):
            return Uniform(s(x.low, te), s(x.high, te), x.src)
        raise ModelError(
            f"cannot compile expression node {type(x).__name__}: {to_text(x)}",
            getattr(x, "src", None),
        )

    def _agg(x: Agg, body: Expr, inner: TypeEnv, te: TypeEnv) -> Expr:
        vars_ = list(x.vars)
        if x.op in ("exists", "forall") and not is_stochastic(body):
            changed = True
            while changed and vars_:
                changed = False
                for i, (v, t) in enumerate(vars_):
                    if x.op == "exists":
                        cs = conjuncts(body)
                        for j, c in enumerate(cs):
                            e = binding_of(c, v)
                            if e is not None:
                                guard = _in_range_guard(e, t, model, inner)
                                rest = cs[:j] + cs[j + 1 :]
                                body = s(and_(guard, subst(and_(*rest), {v: e})), inner)
                                break
                        else:
                            continue
                    else:  # forall v: (v == e => phi)  ==  phi[v:=e]  (if e in range)
                        ds = _forall_disjuncts(body)
                        for j, d in enumerate(ds):
                            e = _is_neg_binding(d, v)
                            if e is not None:
                                guard = _in_range_guard(e, t, model, inner)
                                rest = ds[:j] + ds[j + 1 :]
                                body = s(or_(not_(guard), subst(or_(*rest), {v: e})), inner)
                                break
                        else:
                            continue
                    del vars_[i]
                    changed = True
                    break
        if not vars_:
            return body
        if x.op in ("exists", "forall"):
            # variables the body does not mention only matter if their type is empty
            used = free_vars(body)
            for v, ty in list(vars_):
                if v not in used:
                    if not model.types[ty].objects:
                        return Const(x.op == "forall")
                    vars_.remove((v, ty))
            if not vars_:
                return body
        if isinstance(body, Const):
            n = 1
            for _, t in vars_:
                n *= len(model.types[t].objects)
            if x.op == "exists":
                return Const(bool(body.value) and n > 0)
            if x.op == "forall":
                return Const(bool(body.value) or n == 0)
            if x.op == "sum":
                return Const(body.value * n)
        return Agg(x.op, tuple(vars_), body, x.src)

    return s(e, tenv)


def _forall_disjuncts(body: Expr) -> list[Expr]:
    if isinstance(body, Op) and body.op == "=>":
        return [not_(body.args[0]), *disjuncts(body.args[1])]
    return disjuncts(body)


def _dedup(items: list[Expr]) -> list[Expr]:
    out: list[Expr] = []
    for it in items:
        if it not in out or is_stochastic(it):
            out.append(it)
    return out
