"""Partial evaluation: substitute known values (bound variables, non-fluents) and fold.

Used to prune ground actions whose precondition is false on constants alone, and by the
compiler to specialise expressions per action. The result means the same as the input for
every state; it only has fewer nodes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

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
from rospomdp.model.rewrite import free_vars, subst, transform

if TYPE_CHECKING:
    from rospomdp.model.pomdp import Model


def apply_op(op: str, vals: list) -> bool | int | float:  # noqa: C901 (one arm per operator)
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
    executed ground ``action``; fold constants (``simplify`` in its partial mode). Quantifiers
    over finite types are expanded only when their body folds to a constant for every value (so
    the result stays small)."""
    x = subst(e, {v: Const(i) for v, i in bindings.items()}) if bindings else e
    if action is not None:
        x = transform(x, lambda n: _executed(n, model, action) if isinstance(n, Action) else None)
    return simplify(x, model, {}, partial=True)


def _executed(x: Action, model: Model, action: tuple[str, tuple[int, ...]]) -> Expr:
    """``x`` (an action fluent) when ``action`` is the executed ground action."""
    if x.name != action[0]:
        return FALSE
    conds = []
    for a, v in zip(x.args, action[1], strict=True):
        a = simplify(a, model, {}, partial=True)
        if isinstance(a, Const):
            if a.value != v:
                return FALSE
        else:
            conds.append(Op("==", (a, Const(v))))
    return and_(*conds)


# ---- the compiler's folder: flattening, one-point rule, per-type reasoning -------------------
#: Type environment: variable name -> object/enum type name.
TypeEnv = Mapping[str, str]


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


def simplify(e: Expr, model: Model, tenv: TypeEnv, *, partial: bool = False) -> Expr:  # noqa: C901 (one arm per IR node)
    """Fold constants and non-fluents, flatten logic, apply the one-point rule.

    ``partial`` (for ``partial_eval``, before the model is checked): undefined fluents and
    action fluents are kept as they are, and an exists/forall whose every instance folds to a
    constant is expanded to that constant (grounding prunes on constants alone)."""

    def s(x: Expr, te: TypeEnv) -> Expr:  # noqa: C901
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
                if partial:
                    return Fluent(x.name, fargs, x.primed, x.src)
                raise ModelError(f"undefined fluent '{x.name}' in {to_text(x)}", x.src)
            if fd.kind == "nonfluent" and all(isinstance(a, Const) for a in fargs):
                key = (x.name, tuple(int(a.value) for a in fargs))  # type: ignore[attr-defined]
                return Const(model.nonfluent_values.get(key, fd.default))
            return Fluent(x.name, fargs, x.primed, x.src)
        if isinstance(x, Action):
            if partial:
                return Action(x.name, tuple(s(a, te) for a in x.args), x.src)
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
        if partial and x.op in ("exists", "forall"):
            folded = _expand_if_constant(x.op, vars_, body, inner)
            if folded is not None:
                return folded
        return Agg(x.op, tuple(vars_), body, x.src)

    def _expand_if_constant(
        op: str, vars_: list[tuple[str, str]], body: Expr, inner: TypeEnv
    ) -> Const | None:
        """exists/forall over ``vars_`` as a constant, if every instance of ``body`` folds to
        one (stopping at the first that does not)."""
        vals = []
        for combo in model.ground_args(tuple(t for _, t in vars_)):
            inst = subst(body, {v: Const(i) for (v, _), i in zip(vars_, combo, strict=True)})
            r = s(inst, inner)
            if not isinstance(r, Const):
                return None
            vals.append(bool(r.value))
        return Const(any(vals) if op == "exists" else all(vals))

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
