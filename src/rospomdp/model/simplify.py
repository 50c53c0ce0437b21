"""Partial evaluation: substitute known values (bound variables, non-fluents) and fold.

Used to prune ground actions whose precondition is false on constants alone, and by the
compiler to specialise expressions per action. The result means the same as the input for
every state; it only has fewer nodes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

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
    by_node,
    is_stochastic,
    not_,
    or_,
    to_text,
)
from rospomdp.model.rewrite import free_vars, subst, transform

if TYPE_CHECKING:
    from rospomdp.model.pomdp import Model


def _product(vals: list[Any]) -> Any:
    r = vals[0]
    for v in vals[1:]:
        r = r * v
    return r


#: Operator -> its value on plain argument values (one entry for each operator of ``OPS``).
OP_VALUE: dict[str, Callable[[list[Any]], Any]] = {
    "and": all,
    "or": any,
    "not": lambda v: not v[0],
    "=>": lambda v: (not v[0]) or bool(v[1]),
    "<=>": lambda v: bool(v[0]) == bool(v[1]),
    "==": lambda v: v[0] == v[1],
    "!=": lambda v: v[0] != v[1],
    "<": lambda v: v[0] < v[1],
    "<=": lambda v: v[0] <= v[1],
    ">": lambda v: v[0] > v[1],
    ">=": lambda v: v[0] >= v[1],
    "+": lambda v: sum(v[1:], v[0]),
    "-": lambda v: v[0] - v[1],
    "*": _product,
    "/": lambda v: v[0] / v[1],
    "neg": lambda v: -v[0],
    "min": lambda v: min(v[0], v[1]),
    "max": lambda v: max(v[0], v[1]),
    "abs": lambda v: abs(v[0]),
    "sgn": lambda v: (v[0] > 0) - (v[0] < 0),
    "floor": lambda v: math.floor(v[0]),
    "ceil": lambda v: math.ceil(v[0]),
    "round": lambda v: round(v[0]),
    "exp": lambda v: math.exp(v[0]),
    "ln": lambda v: math.log(v[0]),
    "sqrt": lambda v: math.sqrt(v[0]),
    "pow": lambda v: v[0] ** v[1],
    "mod": lambda v: v[0] % v[1],
    "div": lambda v: v[0] // v[1],
}
#: Aggregate -> its value over the body's values (one entry for each of ``AGGREGATES``).
AGG_VALUE: dict[str, Callable[[list[Any]], Any]] = {
    "exists": any,
    "forall": all,
    "sum": sum,
    "prod": math.prod,
    "min": min,
    "max": max,
}


def apply_op(op: str, vals: list[Any]) -> bool | int | float:
    """The value of ``Op(op, vals)`` on plain values (shared by every evaluator)."""
    fn = OP_VALUE.get(op)
    if fn is None:
        raise ValueError(f"unknown operator {op!r}")
    return fn(vals)  # type: ignore[no-any-return]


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


def simplify(e: Expr, model: Model, tenv: TypeEnv, *, partial: bool = False) -> Expr:
    """Fold constants and non-fluents, flatten logic, apply the one-point rule.

    ``partial`` (for ``partial_eval``, before the model is checked): undefined fluents and
    action fluents are kept as they are, and an exists/forall whose every instance folds to a
    constant is expanded to that constant (grounding prunes on constants alone)."""
    return _Folder(model, partial).s(e, tenv)


class _Folder:
    """``simplify`` for one model: one handler per node type (``_FOLD``)."""

    def __init__(self, model: Model, partial: bool):
        self.model = model
        self.partial = partial

    def s(self, x: Expr, te: TypeEnv) -> Expr:
        return _FOLD[type(x)](self, x, te)

    def obj(self, x: Obj, te: TypeEnv) -> Expr:
        td = self.model.types.get(x.type)
        if td is None or x.name not in td.objects:
            raise ModelError(f"unknown object {to_text(x)} of type '{x.type}'", x.src)
        return Const(td.index(x.name))

    def fluent(self, x: Fluent, te: TypeEnv) -> Expr:
        fargs = tuple(self.s(a, te) for a in x.args)
        fd = self.model.fluents.get(x.name)
        if fd is None:
            if self.partial:
                return Fluent(x.name, fargs, x.primed, x.src)
            raise ModelError(f"undefined fluent '{x.name}' in {to_text(x)}", x.src)
        if fd.kind == "nonfluent" and all(isinstance(a, Const) for a in fargs):
            key = (x.name, tuple(int(a.value) for a in fargs))  # type: ignore[attr-defined]
            return Const(self.model.nonfluent_values.get(key, fd.default))
        return Fluent(x.name, fargs, x.primed, x.src)

    def action(self, x: Action, te: TypeEnv) -> Expr:
        if self.partial:
            return Action(x.name, tuple(self.s(a, te) for a in x.args), x.src)
        raise ModelError(f"action fluent {to_text(x)} left after specialisation", x.src)

    def op(self, x: Op, te: TypeEnv) -> Expr:
        args = [self.s(a, te) for a in x.args]
        logic = _FOLD_LOGIC.get(x.op)
        if logic is not None:
            return logic(self, args, te)
        if all(isinstance(a, Const) for a in args):
            try:
                return Const(apply_op(x.op, [a.value for a in args]))  # type: ignore
            except (ZeroDivisionError, ValueError, OverflowError):
                return Op(x.op, tuple(args), x.src)
        same = _SAME_ARGS.get(x.op)
        if same is not None and args[0] == args[1] and not is_stochastic(args[0]):
            return same
        rule = _FOLD_RULE.get(x.op)
        out = rule(self, x, args, te) if rule is not None else None
        return out if out is not None else Op(x.op, tuple(args), x.src)

    def not_(self, args: list[Expr], te: TypeEnv) -> Expr:
        a = args[0]
        if isinstance(a, Op) and a.op == "not":
            return a.args[0]
        if isinstance(a, Op) and a.op == "==":
            return self.s(Op("!=", a.args), te)
        if isinstance(a, Op) and a.op == "!=":
            return self.s(Op("==", a.args), te)
        return not_(a)

    def implies(self, x: Op, args: list[Expr], te: TypeEnv) -> Expr | None:
        if args[0] == FALSE or args[1] == TRUE:
            return TRUE
        if args[0] == TRUE:
            return args[1]
        if args[1] == FALSE:
            return self.s(Op("not", (args[0],)), te)
        return None

    def if_(self, x: If, te: TypeEnv) -> Expr:
        c = self.s(x.cond, te)
        if c == TRUE:
            return self.s(x.then, te)
        if c == FALSE:
            return self.s(x.else_, te)
        t, f = self.s(x.then, te), self.s(x.else_, te)
        if t == f and not is_stochastic(c):
            return t
        if t == TRUE and f == FALSE:
            return c
        return If(c, t, f, x.src)

    def bernoulli(self, x: Bernoulli, te: TypeEnv) -> Expr:
        p = self.s(x.p, te)
        if isinstance(p, Const) and float(p.value) in (0.0, 1.0):
            return Const(bool(p.value))
        return Bernoulli(p, x.src)

    def discrete(self, x: Discrete, te: TypeEnv) -> Expr:
        outs = [(self.s(v, te), self.s(p, te)) for v, p in x.outcomes]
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

    def agg(self, x: Agg, te: TypeEnv) -> Expr:
        inner = dict(te)
        inner.update({v: t for v, t in x.vars})
        body = self.s(x.body, inner)
        vars_ = list(x.vars)
        if x.op in ("exists", "forall") and not is_stochastic(body):
            body = self.one_point(x.op, vars_, body, inner)
        if not vars_:
            return body
        if x.op in ("exists", "forall"):
            # variables the body does not mention only matter if their type is empty
            used = free_vars(body)
            for v, ty in list(vars_):
                if v not in used:
                    if not self.model.types[ty].objects:
                        return Const(x.op == "forall")
                    vars_.remove((v, ty))
            if not vars_:
                return body
        if isinstance(body, Const):
            folded = self.const_agg(x.op, vars_, body)
            if folded is not None:
                return folded
        if self.partial and x.op in ("exists", "forall"):
            expanded = self.expand_if_constant(x.op, vars_, body, inner)
            if expanded is not None:
                return expanded
        return Agg(x.op, tuple(vars_), body, x.src)

    def one_point(self, op: str, vars_: list[tuple[str, str]], body: Expr, inner: TypeEnv) -> Expr:
        """Eliminate the variables of ``vars_`` (removed from it) that the body binds to one
        value: ``exists v: v == e ^ phi`` -> ``in_range(e) ^ phi[v:=e]`` and ``forall v:
        (v == e => phi)`` -> ``~in_range(e) | phi[v:=e]``; the new body."""
        changed = True
        while changed and vars_:
            changed = False
            for i, (v, t) in enumerate(vars_):
                got = self.bind_one(op, v, t, body, inner)
                if got is None:
                    continue
                body = got
                del vars_[i]
                changed = True
                break
        return body

    def bind_one(self, op: str, v: str, t: str, body: Expr, inner: TypeEnv) -> Expr | None:
        """``body`` with ``v`` eliminated by the one-point rule, or None where it does not
        apply."""
        items = conjuncts(body) if op == "exists" else _forall_disjuncts(body)
        for j, c in enumerate(items):
            e = binding_of(c, v) if op == "exists" else _is_neg_binding(c, v)
            if e is None:
                continue
            guard = _in_range_guard(e, t, self.model, inner)
            rest = items[:j] + items[j + 1 :]
            if op == "exists":
                return self.s(and_(guard, subst(and_(*rest), {v: e})), inner)
            return self.s(or_(not_(guard), subst(or_(*rest), {v: e})), inner)
        return None

    def const_agg(self, op: str, vars_: list[tuple[str, str]], body: Const) -> Expr | None:
        """An aggregate of a constant body over ``vars_``, where it has a closed form."""
        n = 1
        for _, t in vars_:
            n *= len(self.model.types[t].objects)
        if op == "exists":
            return Const(bool(body.value) and n > 0)
        if op == "forall":
            return Const(bool(body.value) or n == 0)
        if op == "sum":
            return Const(body.value * n)
        return None

    def expand_if_constant(
        self, op: str, vars_: list[tuple[str, str]], body: Expr, inner: TypeEnv
    ) -> Const | None:
        """exists/forall over ``vars_`` as a constant, if every instance of ``body`` folds to
        one (stopping at the first that does not)."""
        vals = []
        for combo in self.model.ground_args(tuple(t for _, t in vars_)):
            inst = subst(body, {v: Const(i) for (v, _), i in zip(vars_, combo, strict=True)})
            r = self.s(inst, inner)
            if not isinstance(r, Const):
                return None
            vals.append(bool(r.value))
        return Const(any(vals) if op == "exists" else all(vals))


def _fold_plus(folder: _Folder, x: Op, args: list[Expr], te: TypeEnv) -> Expr | None:
    """``+`` without its integer zeros."""
    rest = [a for a in args if not (isinstance(a, Const) and type(a.value) is int and a.value == 0)]
    if len(rest) == len(args):
        return None
    if not rest:
        return Const(0)
    return rest[0] if len(rest) == 1 else Op(x.op, tuple(rest), x.src)


_Rule = Callable[[_Folder, Op, list[Expr], TypeEnv], Expr | None]
#: and/or/not, folded before (instead of) constant folding
_FOLD_LOGIC: dict[str, Callable[[_Folder, list[Expr], TypeEnv], Expr]] = {
    "and": lambda f, args, te: and_(*_dedup([c for a in args for c in conjuncts(a)])),
    "or": lambda f, args, te: or_(*_dedup([c for a in args for c in disjuncts(a)])),
    "not": _Folder.not_,
}
#: the value of a comparison of two equal deterministic arguments
_SAME_ARGS = {"==": TRUE, "<=": TRUE, ">=": TRUE, "!=": FALSE, "<": FALSE, ">": FALSE}
#: per-operator rules after constant folding (None: keep the operation)
_FOLD_RULE: dict[str, _Rule] = {"=>": _Folder.implies, "+": _fold_plus}

_FOLD: dict[type[Expr], Callable[[_Folder, Any, TypeEnv], Expr]] = by_node(
    "simplify",
    {
        Const: lambda f, x, te: x,
        Var: lambda f, x, te: x,
        Obj: _Folder.obj,
        Fluent: _Folder.fluent,
        Action: _Folder.action,
        Op: _Folder.op,
        If: _Folder.if_,
        Agg: _Folder.agg,
        Bernoulli: _Folder.bernoulli,
        Discrete: _Folder.discrete,
        Normal: lambda f, x, te: Normal(f.s(x.mean, te), f.s(x.var, te), x.src),
        Uniform: lambda f, x, te: Uniform(f.s(x.low, te), f.s(x.high, te), x.src),
    },
)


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
