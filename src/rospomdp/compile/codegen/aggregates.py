"""Aggregates (``sum``/``prod``/``exists``/``forall``/``min``/``max`` over typed variables) as
generated code: dense loops, or, when the body has a part known at generation time (a
non-fluent guard), only the tuples where it holds: unrolled, one index per row, CSR index
lists per row, or (fast form) the ``popcount`` of a bool fluent's bit mask and a set mask."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from rospomdp.compile.codegen.emit import Block, Ctx, cast, int_array, lit
from rospomdp.compile.codegen.tables import NOT_CONSTANT, const_fn
from rospomdp.compile.lower import conjuncts, disjuncts, free_vars, simplify, subst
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
    Op,
    Uniform,
    Var,
    and_,
    not_,
    or_,
)

if TYPE_CHECKING:
    from rospomdp.compile.codegen.expr import ExprEmitter

#: Largest (outer binding x aggregate tuple) space searched for a constant guard's lists.
SPARSE_LIMIT = 1 << 18
#: A guard with no outer variables that holds for at most this many tuples is unrolled.
UNROLL_LIMIT = 8
#: A bool fluent with at most this many instances can be a one-word bit mask (fast form).
MASK_LIMIT = 63

#: the value an aggregate starts from, by result type (``exists``/``forall`` are bool)
_INIT = {
    ("sum", "int"): "0",
    ("prod", "int"): "1",
    ("sum", "real"): "0.0",
    ("prod", "real"): "1.0",
    ("exists", "bool"): "False",
    ("forall", "bool"): "True",
    ("min", "int"): "np.int64(9223372036854775807)",
    ("max", "int"): "np.int64(-9223372036854775807)",
    ("min", "real"): "np.inf",
    ("max", "real"): "(-np.inf)",
}
#: the statement folding one body value ``{c}`` into the accumulator ``{t}``
_FOLD = {
    "sum": "{t} += {c}",
    "prod": "{t} *= {c}",
    "min": "{t} = min({t}, {c})",
    "max": "{t} = max({t}, {c})",
}
#: the identity of a filtering aggregate (the body's value where its guard is false)
_IDENTITY = {"sum": 0, "exists": 0, "prod": 1, "forall": 1}


def result_type(op: str, body_type: str) -> str:
    if op in ("exists", "forall"):
        return "bool"
    return "int" if body_type == "bool" else body_type


def gen_agg(em: ExprEmitter, e: Agg, ctx: Ctx, blk: Block) -> str:
    """Code of aggregate ``e``: sparse when it can be, else dense nested loops."""
    if em.sparse:
        code = try_sparse(em, e, ctx, blk)
        if code is not None:
            return code
    t = em.new()
    bt = em.etype(e.body)
    rt = result_type(e.op, bt)
    if e.op in ("min", "max"):
        rt = "real" if bt == "real" else "int"
    init = _INIT.get((e.op, rt))
    if init is None:
        raise em.err(f"unknown aggregate '{e.op}'", e, ctx)
    blk.emit(f"{t} = {init}")
    vm, te, ind = em.loops(list(e.vars), blk, 0)
    inner = ctx.child(vm, te)
    body = Block()
    if e.op in ("exists", "forall"):
        c = em.as_bool(e.body, inner, body)
        blk.splice(body, ind)
        if e.op == "exists":
            blk.emit(f"if {c}:", ind)
            blk.emit(f"{t} = True", ind + 1)
        else:
            blk.emit(f"if not {c}:", ind)
            blk.emit(f"{t} = False", ind + 1)
        blk.emit("break", ind + 1)
        for k in range(len(e.vars) - 1, 0, -1):
            blk.emit(f"if {t} == {lit(e.op == 'exists')}:", k)
            blk.emit("break", k + 1)
        return t
    c = em.gen(e.body, inner, body)
    blk.splice(body, ind)
    c = cast(c, bt, "int" if bt == "bool" else bt)
    blk.emit(_FOLD[e.op].format(t=t, c=c), ind)
    return t


def is_const(em: ExprEmitter, x: Expr, bound: set[str]) -> bool:
    """``x`` is deterministic, state- and action-free and reads only ``bound`` variables
    (so its value per binding is known at generation time)."""
    for n in x.walk():
        if isinstance(n, Action) or isinstance(n, Bernoulli | Discrete | Normal | Uniform):
            return False
        if isinstance(n, Fluent) and em.m.fluents[n.name].kind != "nonfluent":
            return False
    return free_vars(x) <= bound


def sparse_split(
    em: ExprEmitter, e: Agg, ok: Callable[[Expr], bool]
) -> tuple[Expr, Expr, str] | None:
    """``(guard, rest, form)`` with ``guard`` the body's constant part: ``filter`` when
    the body equals the aggregate's identity wherever the guard is false (so only the
    guard's tuples count: ``sum [G ^ B]``, ``exists [G ^ B]``, ``forall [G => B]``,
    ``prod [if G then X else 1]``, ``sum [G * X]``), ``absorb`` when it equals the
    absorbing value there (``forall [G ^ B]``, ``prod [G ^ B]``, ``exists [~G | B]``)."""
    op, body = e.op, e.body
    ident = _IDENTITY.get(op)
    if ident is None:
        return None

    def part(items: list[Expr]) -> tuple[list[Expr], list[Expr]]:
        return [c for c in items if ok(c)], [c for c in items if not ok(c)]

    if isinstance(body, If) and isinstance(body.else_, Const) and body.else_.value == ident:
        g, r = part(conjuncts(body.cond))
        if g:
            rest = If(and_(*r), body.then, body.else_) if r else body.then
            return and_(*g), rest, "filter"
    if em.etype(body) == "bool":
        if op in ("exists", "sum"):
            g, r = part(conjuncts(body))
            if g:
                return and_(*g), and_(*r), "filter"
        if op == "forall":
            if isinstance(body, Op) and body.op == "=>":
                g, r = part(conjuncts(body.args[0]))
                if g:
                    rest = Op("=>", (and_(*r), body.args[1])) if r else body.args[1]
                    return and_(*g), rest, "filter"
            g, r = part(disjuncts(body))
            if g:
                return not_(or_(*g)), or_(*r), "filter"
        if op in ("forall", "prod"):
            g, r = part(conjuncts(body))
            if g:
                return and_(*g), and_(*r), "absorb"
        if op == "exists":
            g, r = part(disjuncts(body))
            if g:
                return not_(or_(*g)), or_(*r), "absorb"
    if op == "sum" and isinstance(body, Op) and body.op == "*":
        consts = [k for k, f in enumerate(body.args) if ok(f)]
        if consts:
            guard = and_(
                *(
                    body.args[k]
                    if em.etype(body.args[k]) == "bool"
                    else Op("!=", (body.args[k], Const(0)))
                    for k in consts
                )
            )
            keep = [f for k, f in enumerate(body.args) if k not in consts or em.etype(f) != "bool"]
            rest = Const(1) if not keep else keep[0] if len(keep) == 1 else Op("*", tuple(keep))
            return guard, rest, "filter"
    return None


def guard_lists(
    em: ExprEmitter,
    guard: Expr,
    outer: list[str],
    otypes: list[str],
    avars: list[str],
    atypes: list[str],
) -> tuple[tuple[Any, ...], list[list[tuple[int, ...]]]] | None:
    """Per outer binding (row-major), the aggregate tuples where ``guard`` holds (memo
    key, lists); memoised per guard up to variable names."""
    ren = {v: Var(f"#o{j}") for j, v in enumerate(outer)}
    ren.update({v: Var(f"#a{j}") for j, v in enumerate(avars)})
    key = (subst(guard, ren), tuple(otypes), tuple(atypes))
    if key in em.guard_memo:
        got = em.guard_memo[key]
        return None if got is None else (key, got)
    lists: list[list[tuple[int, ...]]] | None = []
    tuples = list(em.m.ground_args(tuple(atypes)))
    holds = const_fn(em.m, guard)
    try:
        for row in em.m.ground_args(tuple(otypes)):
            b = dict(zip(outer, row, strict=True))
            hits = []
            for tup in tuples:
                b.update(zip(avars, tup, strict=True))
                if holds(b):
                    hits.append(tup)
            lists.append(hits)  # type: ignore[union-attr]
    except (*NOT_CONSTANT, KeyError):
        lists = None
    em.guard_memo[key] = lists
    return None if lists is None else (key, lists)


def csr_tables(
    em: ExprEmitter, key: tuple[Any, ...], lists: list[list[tuple[int, ...]]]
) -> tuple[str, str]:
    """Names of the module constants (offsets, indices) holding ``lists`` as CSR."""
    if key in em.csr_names:
        return em.csr_names[key]
    off = [0]
    flat: list[int] = []
    for hits in lists:
        off.append(off[-1] + len(hits))
        for tup in hits:
            flat.extend(tup)
    nv = len(key[2])  # the aggregate's variables
    off_name = em.tables.intern("SPO", int_array(off))
    idx_text = int_array(flat) + (f".reshape({off[-1]}, {nv})" if nv > 1 else "")
    em.csr_names[key] = (off_name, em.tables.intern("SPI", idx_text))
    return em.csr_names[key]


def try_sparse(em: ExprEmitter, e: Agg, ctx: Ctx, blk: Block) -> str | None:
    """``e`` iterated only over the tuples where its body's constant guard holds (CSR
    lists per binding of the guard's outer variables, or unrolled when there are none and
    few tuples); None when the body has no such guard or it is not worth it."""
    avars = [v for v, _ in e.vars]
    atypes = [t for _, t in e.vars]
    bound = set(avars) | {v for v in ctx.vars if v in ctx.tenv}
    split = sparse_split(em, e, lambda c: is_const(em, c, bound))
    if split is None:
        return None
    guard, rest, form = split
    outer = sorted(free_vars(guard) - set(avars))
    otypes = [ctx.tenv[v] for v in outer]
    n_rows = math.prod(em.sizes(tuple(otypes)))
    total = math.prod(em.sizes(tuple(atypes)))
    if n_rows * total > SPARSE_LIMIT or total == 0:
        return None
    got = guard_lists(em, guard, outer, otypes, avars, atypes)
    if got is None:
        return None
    key, lists = got
    if all(len(h) == total for h in lists):
        return None  # the guard always holds: nothing to skip
    op = e.op
    bt = em.etype(e.body)
    rt = result_type(op, bt)
    init = _INIT[(op, rt)]
    absorbing = lit(op == "exists") if rt == "bool" else ("0" if rt == "int" else "0.0")
    tenv = dict(zip(avars, atypes, strict=True))

    def value(x: Expr, c: Ctx, b: Block) -> str:
        if rt == "bool":
            return em.as_bool(x, c, b)
        return cast(cast(em.gen(x, c, b), em.etype(x), bt), bt, rt)

    if not outer and (
        len(lists[0]) <= UNROLL_LIMIT or (form == "absorb" and len(lists[0]) < total)
    ):
        hits = lists[0]
        if form == "absorb" and len(hits) < total:
            return absorbing
        items = [
            simplify(
                subst(rest, {v: Const(i) for v, i in zip(avars, tup, strict=True)}),
                em.m,
                ctx.tenv,
            )
            for tup in hits
        ]
        if not items:
            return init
        if op == "exists":
            return em.as_bool(or_(*items), ctx, blk)
        if op == "forall":
            return em.as_bool(and_(*items), ctx, blk)
        codes = [value(x, ctx, blk) for x in items]
        return "(" + (" + " if op == "sum" else " * ").join(codes) + ")"
    if form == "filter" and all(not h for h in lists):
        return init
    if form == "absorb" and all(len(h) < total for h in lists):
        return absorbing
    row = em.index_code(0, tuple(otypes), [ctx.vars[v] for v in outer])
    if form == "filter" and len(avars) == 1 and all(len(h) <= 1 for h in lists):
        # a functional guard (a grid's NORTH, a cell's successor): one index or -1 per row
        one = em.tables.intern("SP1", int_array([h[0][0] if h else -1 for h in lists]))
        t, lv = em.new(), em.new("i")
        blk.emit(f"{t} = {init}")
        blk.emit(f"{lv} = {one}[{row}]")
        blk.emit(f"if {lv} >= 0:")
        body = Block()
        c = value(rest, ctx.child({avars[0]: lv}, tenv), body)
        blk.splice(body, 1)
        blk.emit(f"{t} = {c}", 1)
        return t
    bits = try_bitmask(em, op, form, rest, avars, atypes, ctx, lists, row)
    if bits is not None:
        return bits
    off_name, idx_name = csr_tables(em, key, lists)
    t = em.new()
    blk.emit(f"{t} = {init}")
    ind = 0
    if form == "absorb":
        blk.emit(f"if {off_name}[{row} + 1] - {off_name}[{row}] < {total}:")
        blk.emit(f"{t} = {absorbing}", 1)
        blk.emit("else:")
        ind = 1
    k = em.new("k")
    blk.emit(f"for {k} in range({off_name}[{row}], {off_name}[{row} + 1]):", ind)
    vm = {}
    for j, v in enumerate(avars):
        lv = em.new("i")
        vm[v] = lv
        blk.emit(
            f"{lv} = {idx_name}[{k}]" if len(avars) == 1 else f"{lv} = {idx_name}[{k}, {j}]",
            ind + 1,
        )
    inner = ctx.child(vm, tenv)
    body = Block()
    c = value(rest, inner, body)
    blk.splice(body, ind + 1)
    if op in ("exists", "forall"):
        blk.emit(f"if {c}:" if op == "exists" else f"if not {c}:", ind + 1)
        blk.emit(f"{t} = {lit(op == 'exists')}", ind + 2)
        blk.emit("break", ind + 2)
    else:
        blk.emit(_FOLD[op].format(t=t, c=c), ind + 1)
    return t


def try_bitmask(
    em: ExprEmitter,
    op: str,
    form: str,
    rest: Expr,
    avars: list[str],
    atypes: list[str],
    ctx: Ctx,
    lists: list[list[tuple[int, ...]]],
    row: str,
) -> str | None:
    """A filtered ``sum``/``exists``/``forall`` of one small bool state fluent (or its
    negation) over constant per-row sets, as ``popcount``/compare of the fluent's bit
    mask (computed once per step) with a per-row set mask: no data-dependent loop."""
    if not (
        em.fast
        and em.in_step
        and ctx.cur == "s"
        and form == "filter"
        and len(avars) == 1
        and op in ("sum", "exists", "forall")
    ):
        return None
    x, neg = rest, False
    if isinstance(x, Op) and x.op == "not":
        x, neg = x.args[0], True
    if not (isinstance(x, Fluent) and not x.primed and x.args == (Var(avars[0]),)):
        return None
    f = em.m.fluents.get(x.name)
    if (
        f is None
        or f.kind != "state"
        or f.range != "bool"
        or f.params != tuple(atypes)
        or len(em.m.types[atypes[0]].objects) > MASK_LIMIT
    ):
        return None
    nm = em.tables.intern("NM", int_array([sum(1 << tup[0] for tup in hits) for hits in lists]))
    if f.name not in em.bitmasks:
        em.bitmasks[f.name] = (
            f"bm{len(em.bitmasks)}",
            em.g.state.base[f.name],
            len(em.m.types[atypes[0]].objects),
        )
    bm = em.bitmasks[f.name][0]
    code = f"({'~' if neg else ''}{bm} & {nm}[{row}])"
    if op == "sum":
        return f"popcount({code})"
    return f"({code} != 0)" if op == "exists" else f"({code} == {nm}[{row}])"
