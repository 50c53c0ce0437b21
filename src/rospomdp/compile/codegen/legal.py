"""The generated ``legal``: each ground action's precondition as a list of (state index,
value) literals in the ``PRE_*`` tables, or, where it is not such a conjunction, the
schema's specialised precondition as code."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from rospomdp.compile.codegen.emit import Block, Ctx
from rospomdp.compile.codegen.step import spec
from rospomdp.compile.lower import conjuncts, param_var, schema_env, subst
from rospomdp.errors import ModelError
from rospomdp.model.expr import Const, Expr, Fluent, Op, Var, is_stochastic, to_text
from rospomdp.model.pomdp import ActionDef, GroundKey
from rospomdp.model.simplify import partial_eval

if TYPE_CHECKING:
    from rospomdp.compile.codegen.expr import ExprEmitter


@dataclass(frozen=True)
class LiteralTables:
    """Per ground action ``a``: its literals are ``idx/val[start[a] : start[a] + count[a]]``;
    ``count[a] == -1`` when its precondition is not a conjunction of literals."""

    start: list[int]
    count: list[int]
    idx: list[int]
    val: list[int]


def literal_tables(em: ExprEmitter) -> LiteralTables:
    t = LiteralTables([], [], [], [])
    for ga in em.g.actions:
        a = em.m.actions[ga.schema]
        b = {v: i for (v, _), i in zip(a.params, ga.args, strict=True)}
        pre = partial_eval(a.precondition, em.m, b, action=(ga.schema, ga.args))
        lits = _literals(em, pre)
        t.start.append(len(t.idx))
        if lits is None:
            t.count.append(-1)
            continue
        t.count.append(len(lits))
        for i, v in lits:
            t.idx.append(i)
            t.val.append(v)
    return t


def legal_body(em: ExprEmitter, schemas: list[ActionDef], slow: list[int]) -> Block:
    """The statements of ``_legal(s, a)``: the literal tables, then the code of the
    ``slow`` schemas' preconditions."""
    lg = Block()
    lg.emit("n = PRE_N[a]")
    lg.emit("if n >= 0:")
    lg.emit("k0 = PRE_START[a]", 1)
    lg.emit("for k in range(k0, k0 + n):", 1)
    lg.emit("if s[PRE_IDX[k]] != PRE_VAL[k]:", 2)
    lg.emit("return False", 3)
    lg.emit("return True", 1)
    if slow:
        lg.emit("sch = ACT_SCHEMA[a]")
        for j, si in enumerate(slow):
            a = schemas[si]
            lg.emit(f"{'if' if j == 0 else 'elif'} sch == {si}:")
            for k in range(len(a.params)):
                lg.emit(f"p{k} = ACT_ARGS[a, {k}]", 1)
            pmap = {v: Var(param_var(k)) for k, (v, _) in enumerate(a.params)}
            pre = spec(em, subst(a.precondition, pmap), a, schema_env(a))
            if is_stochastic(pre):
                raise ModelError(
                    f"the precondition of '{a.name}' is random: {to_text(a.precondition)}",
                    a.src,
                )
            ctx = Ctx(
                {param_var(k): f"p{k}" for k in range(len(a.params))},
                schema_env(a),
                primed=None,
                where=f"precondition of '{a.name}'",
            )
            b = Block()
            code = em.as_bool(pre, ctx, b)
            lg.splice(b, 1)
            lg.emit(f"return {code}", 1)
    lg.emit("return False")
    return lg


def _literals(em: ExprEmitter, e: Expr) -> list[tuple[int, int]] | None:
    out = []
    for c in conjuncts(e):
        lit = _literal(em, c)
        if lit is None:
            return None
        out.append(lit)
    return out


def _literal(em: ExprEmitter, c: Expr) -> tuple[int, int] | None:
    """``(state index, value)`` of ``f(consts)``, ``~f(consts)`` or ``f(consts) == k``."""
    neg = False
    if isinstance(c, Op) and c.op == "not":
        c, neg = c.args[0], True
    if isinstance(c, Fluent):
        key = _state_key(em, c)
        if key is None or em.m.fluents[c.name].range != "bool":
            return None
        return (em.g.state.index[key], 0 if neg else 1)
    if not neg and isinstance(c, Op) and c.op == "==":
        a, b = c.args
        if isinstance(a, Const):
            a, b = b, a
        if isinstance(a, Fluent) and isinstance(b, Const) and not isinstance(b.value, float):
            key = _state_key(em, a)
            if key is not None:
                return (em.g.state.index[key], int(b.value))
    return None


def _state_key(em: ExprEmitter, c: Fluent) -> GroundKey | None:
    f = em.m.fluents.get(c.name)
    if f is None or f.kind != "state" or c.primed:
        return None
    if not all(isinstance(x, Const) for x in c.args):
        return None
    return (c.name, tuple(int(x.value) for x in c.args))  # type: ignore[attr-defined]
