"""The body of the generated ``step``: copy ``s`` to ``out``, refuse an illegal action, then
one branch per action *schema* (never per ground action: numba's compile time grows faster
than linearly with the number of branches) that reads the ground arguments from ``ACT_ARGS``,
computes the live intermediate fluents, writes only the state instances the schema can change
(indexed writes; loops only for CPF cases that bind no instance), the observation id and the
reward; then goal and terminal on ``s'``. The branches are emitted merged (``merge``): what
several schemas run alike is compiled once."""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from rospomdp.compile.codegen.emit import Block, Ctx, cast, ident, int_array, lit
from rospomdp.compile.codegen.exprtypes import fluent_type
from rospomdp.compile.codegen.merge import merge_branches
from rospomdp.compile.codegen.obscoding import FNV_OFFSET, ObsCoding, obs_coding
from rospomdp.compile.lower import (
    TypeEnv,
    _in_range_guard,
    binding_of,
    conjuncts,
    free_vars,
    param_var,
    schema_env,
    simplify,
    specialise,
    subst,
)
from rospomdp.errors import ModelError
from rospomdp.model.expr import FALSE, TRUE, Bernoulli, Expr, Fluent, If, Var, and_, is_stochastic
from rospomdp.model.pomdp import ActionDef, FluentDef

if TYPE_CHECKING:
    from rospomdp.compile.codegen.expr import ExprEmitter


def spec(em: ExprEmitter, e: Expr, a: ActionDef | None, tenv: TypeEnv) -> Expr:
    """``e`` specialised to schema ``a`` (None: no action) and simplified."""
    return simplify(specialise(e, a), em.m, tenv)


def cpf_env(f: FluentDef, base: TypeEnv) -> dict[str, str]:
    assert f.cpf is not None
    return {**base, **dict(zip(f.cpf.vars, f.params, strict=True))}


def interm_order(em: ExprEmitter) -> list[FluentDef]:
    ims = em.m.fluents_of("interm")
    return sorted(ims, key=lambda f: (f.level, ims.index(f)))


@dataclass
class Piece:
    """One statement group of a schema's branch, in order: an intermediate fluent, one state
    fluent's writes, the observation id or the reward. ``key`` says what it computes (its
    specialised expression and every intermediate definition it reads, transitively); None
    when that depends on the schema (it reads the action's arguments)."""

    kind: str  # "interm", "write", "obs" or "reward"
    fluent: FluentDef | None
    expr: Expr | None
    key: Hashable | None
    #: emitted (non-macro) intermediates it reads, transitively
    reads: frozenset[str] = frozenset()
    obs: list[tuple[FluentDef, Expr | None]] = field(default_factory=list)
    coding: ObsCoding | None = None


@dataclass
class Branch:
    """A schema's pieces and the naming context they are emitted in."""

    schema: ActionDef
    index: int
    ctx: Ctx
    pieces: list[Piece]
    #: the reward (the last piece) may be computed anywhere after the intermediates
    reward_movable: bool = False


def step_body(em: ExprEmitter, schemas: list[ActionDef], act_schema: list[int]) -> Block:
    """The statements of ``step(s, a, out, rng)``. Pieces that every schema's branch starts
    (or ends) with, computing the same thing, are emitted once before (after) the branches:
    the same statements in the same order, so the same draws, in less code to compile."""
    m = em.m
    st = Block()
    st.emit(f"for i in range({em.g.state.size}):")
    st.emit("out[i] = s[i]", 1)
    st.emit("if not _legal(s, a):")
    st.emit(f"return np.int64(-1), {lit(float(m.invalid_penalty))}, False", 1)
    st.emit("sch = ACT_SCHEMA[a]")
    st.emit("oid = np.int64(0)")
    st.emit("r = 0.0")
    live = [schema_pieces(em, a, si) for si, a in enumerate(schemas) if si in act_schema]
    n_pre, n_post = _common_ends([b.pieces for b in live])
    if live and all(b.reward_movable for b in live):
        # the reward placed where branches stop sharing pieces (or shared itself), if that
        # lets more pieces be shared
        lists = [b.pieces[:-1] for b in live]
        pre, post = _common_ends(lists)
        rewards = [b.pieces[-1] for b in live]
        hoisted = {p.fluent.name for p in lists[0][:pre] if p.kind == "interm" and p.fluent}
        shared = rewards[0].key is not None and rewards[0].reads <= hoisted
        shared = shared and all(r.key == rewards[0].key for r in rewards)
        if pre + shared + post > n_pre + n_post:
            for b, x, r in zip(live, lists, rewards, strict=True):
                b.pieces = [*x[:pre], r, *x[pre:]]
            n_pre, n_post = pre + shared, post
    em.in_step = True
    before, after = Block(), Block()
    for k in range(n_pre):
        emit_piece(em, live[0], live[0].pieces[k], before, shared=True, others=live[1:])
    branches: list[tuple[int, Block]] = []
    for b in live:
        blk = Block()
        middle = b.pieces[n_pre : len(b.pieces) - n_post]
        if middle:
            for k in range(len(b.schema.params)):
                blk.emit(f"p{k} = ACT_ARGS[a, {k}]")
        for piece in middle:
            emit_piece(em, b, piece, blk)
        if not blk.lines:
            blk.emit("pass")
        branches.append((b.index, blk))
    for piece in live[0].pieces[len(live[0].pieces) - n_post :]:
        emit_piece(em, live[0], piece, after, shared=True)
    em.in_step = False
    for bm, base, cnt in em.bitmasks.values():  # bit j = instance j is true in ``s``
        st.emit(f"{bm} = np.int64(0)")
        st.emit(f"for jm in range({cnt}):")
        st.emit(f"{bm} |= np.int64(s[{f'{base} + jm' if base else 'jm'}] != 0) << jm", 1)
    st.splice(before, 0)
    if any(blk.lines != ["pass"] for _, blk in branches):
        merged = merge_branches(branches) if len(branches) > 1 else None
        if merged is not None:
            st.splice(merged, 0)
        else:
            for j, (si, blk) in enumerate(branches):
                st.emit(f"{'if' if j == 0 else 'elif'} sch == {si}:")
                st.splice(blk, 1)
    st.splice(after, 0)
    st.emit("done = False")
    goal_ctx = Ctx({}, {}, cur="out", primed="out", where="goal")
    if m.goal is not None:
        ge = spec(em, m.goal.condition, None, {})
        gb = Block()
        c = em.as_bool(ge, goal_ctx, gb)
        st.splice(gb, 0)
        st.emit(f"if {c}:")
        st.emit(f"r += {lit(float(m.goal.reward))}", 1)
        st.emit("done = True", 1)
    if m.terminal is not None:
        goal_ctx.where = "terminal condition"
        te = spec(em, m.terminal, None, {})
        gb = Block()
        c = em.as_bool(te, goal_ctx, gb)
        st.splice(gb, 0)
        st.emit(f"if {c}:")
        st.emit("done = True", 1)
    st.emit("return oid, r, done")
    return st


def _common_ends(lists: list[list[Piece]]) -> tuple[int, int]:
    """How many leading and trailing pieces all branches share (same keys); a shared
    trailing piece must read only intermediates computed in the shared leading ones."""
    if not lists:
        return 0, 0
    n = min(len(x) for x in lists)
    pre = 0
    while (
        pre < n
        and lists[0][pre].key is not None
        and all(x[pre].key == lists[0][pre].key for x in lists)
    ):
        pre += 1
    hoisted = {p.fluent.name for p in lists[0][:pre] if p.kind == "interm" and p.fluent}
    post = 0
    while post < n - pre:
        p0 = lists[0][len(lists[0]) - 1 - post]
        if p0.key is None or not p0.reads <= hoisted:
            break
        if not all(x[len(x) - 1 - post].key == p0.key for x in lists):
            break
        post += 1
    return pre, post


def schema_pieces(em: ExprEmitter, a: ActionDef, si: int) -> Branch:
    """Schema ``a``'s (index ``si``) branch as pieces; deterministic parametric
    intermediates become macros of its context (expanded where read, no code of their own)."""
    penv = schema_env(a)
    vars_ = {param_var(k): f"p{k}" for k in range(len(a.params))}
    # specialise every piece first, then compute only the live intermediates
    nxt: list[tuple[FluentDef, Expr]] = []
    for f in em.m.fluents_of("state"):
        if f.cpf is None:
            continue
        e = spec(em, f.cpf.expr, a, cpf_env(f, penv))
        if e != frame(f):
            nxt.append((f, e))
    coding = obs_coding(em.m, a)
    obs: list[tuple[FluentDef, Expr | None]] = []
    for name in coding.fluents:
        f = em.m.fluents[name]
        obs.append((f, None if f.cpf is None else spec(em, f.cpf.expr, a, cpf_env(f, penv))))
    reward = spec(em, em.m.reward, a, penv)
    ims = {
        f.name: (f, spec(em, f.cpf.expr, a, cpf_env(f, penv)))
        for f in interm_order(em)
        if f.cpf is not None
    }
    live = _live_interms([e for _, e in nxt] + [e for _, e in obs if e is not None] + [reward], ims)
    ctx = Ctx(vars_, dict(penv), interm={})
    pieces: list[Piece] = []
    emitted: set[str] = set()

    def piece(kind: str, f: FluentDef | None, exprs: list[Expr], key: Hashable) -> Piece:
        defs, reads = _definitions(exprs, ims, ctx.macros)
        params = any(
            isinstance(x, Var) and x.name.startswith("$p") for e in exprs for x in e.walk()
        )
        params = params or any(
            isinstance(x, Var) and x.name.startswith("$p") for _, d in defs for x in d.walk()
        )
        return Piece(kind, f, None, None if params else (key, defs), frozenset(reads & emitted))

    for f in _topo(interm_order(em), ims, live):
        if f.cpf is None:
            raise ModelError(f"intermediate fluent '{f.name}' has no CPF", f.src)
        e = ims[f.name][1]
        if (
            f.params
            and not is_stochastic(e)
            and not any(isinstance(x, Fluent) and x.primed for x in e.walk())
        ):
            # deterministic: expand at each read instead of filling an array (no
            # allocation, so the step can run without reference counting)
            ctx.macros[f.name] = (f.cpf.vars, e)
            continue
        p = piece("interm", f, [e], ("interm", f.name, e))
        p.expr = e
        pieces.append(p)
        emitted.add(f.name)
    for f, e in nxt:
        p = piece("write", f, [e], ("write", f.name, e))
        p.expr = e
        pieces.append(p)
    p = piece("obs", None, [e for _, e in obs if e is not None], ("obs", coding, tuple(obs)))
    p.obs, p.coding = obs, coding
    pieces.append(p)
    p = piece("reward", None, [reward], ("reward", reward))
    p.expr = reward
    pieces.append(p)
    # a reward that draws nothing and reads only ``s`` (no next-state fluent, here or in the
    # macros it expands) commutes with the writes and the observation
    defs, _ = _definitions([reward], ims, ctx.macros)
    movable = not any(
        is_stochastic(x) or any(isinstance(n, Fluent) and n.primed for n in x.walk())
        for x in [reward, *(d for _, d in defs)]
    )
    return Branch(a, si, ctx, pieces, movable)


def _definitions(
    exprs: list[Expr],
    ims: dict[str, tuple[FluentDef, Expr]],
    macros: dict[str, tuple[tuple[str, ...], Expr]],
) -> tuple[tuple[tuple[str, Expr], ...], set[str]]:
    """The intermediate definitions ``exprs`` read, transitively (sorted by name), and the
    names of those read that are not macros."""
    seen: dict[str, Expr] = {}
    todo = list(exprs)
    while todo:
        for x in todo.pop().walk():
            if isinstance(x, Fluent) and x.name in ims and x.name not in seen:
                seen[x.name] = ims[x.name][1]
                todo.append(seen[x.name])
    return tuple(sorted(seen.items())), {n for n in seen if n not in macros}


def emit_piece(
    em: ExprEmitter,
    b: Branch,
    p: Piece,
    blk: Block,
    shared: bool = False,
    others: list[Branch] | None = None,
) -> None:
    """Code of piece ``p`` of branch ``b`` (``shared``: emitted once for every branch; an
    intermediate it computes is then named for all of them, ``others`` included)."""
    a = b.schema
    if p.kind == "interm":
        f, e = p.fluent, p.expr
        assert f is not None and f.cpf is not None and e is not None
        ctx = b.ctx.child({}, {})
        ctx.primed = None
        ctx.where = f"intermediate fluent '{f.name}' under action '{a.name}'"
        tt = fluent_type(f)
        stem = "c" if shared else f"b{b.index}"
        if not f.params:
            sub = Block()
            code = em.as_type(e, tt, ctx, sub)
            blk.splice(sub, 0)
            name = f"{stem}_{ident(f.name)}"
            blk.emit(f"{name} = {code}")
        else:
            name = f"{stem}_I{len(b.ctx.interm)}"
            n = math.prod(em.sizes(f.params))
            dt = "np.float64" if tt == "real" else "np.int64"
            blk.emit(f"{name} = np.empty({n}, dtype={dt})")
            em.allocates = True
            vm, te, i2 = em.loops(list(zip(f.cpf.vars, f.params, strict=True)), blk, 0)
            sub = Block()
            code = em.gen(e, ctx.child(vm, te), sub)
            blk.splice(sub, i2)
            idx = em.index_code(0, f.params, [vm[v] for v in f.cpf.vars])
            blk.emit(
                f"{name}[{idx}] = {cast(code, em.etype(e), 'real' if tt == 'real' else 'int')}",
                i2,
            )
        for other in [b, *(others or [])]:
            other.ctx.interm[f.name] = name
    elif p.kind == "write":
        f, e = p.fluent, p.expr
        assert f is not None and e is not None
        ctx = b.ctx.child({}, {})
        ctx.primed = None
        ctx.where = f"next-state CPF of '{f.name}' under action '{a.name}'"
        gen_writes(em, f, e, ctx, blk, 0)
    elif p.kind == "obs":
        assert p.coding is not None
        gen_obs(em, p.coding, p.obs, b.ctx, blk, 0, a)
    else:
        assert p.expr is not None
        ctx = b.ctx.child({}, {})
        ctx.where = f"reward under action '{a.name}'"
        sub = Block()
        code = em.as_type(p.expr, "real", ctx, sub)
        blk.splice(sub, 0)
        blk.emit(f"r = {code}")


def gen_writes(em: ExprEmitter, f: FluentDef, e: Expr, ctx: Ctx, blk: Block, ind: int) -> None:
    """Writes of one state fluent's specialised CPF: indexed where a case binds the
    instance, looped where it does not; cases are emitted last-first so the first case
    that holds wins (every case reads only ``s``)."""
    assert f.cpf is not None
    cvars = list(f.cpf.vars)
    ctypes = dict(zip(cvars, f.params, strict=True))
    chain: list[tuple[Expr, Expr]] = []
    x = e
    while isinstance(x, If):
        chain.append((x.cond, x.then))
        x = x.else_
    if x == frame(f):
        cases, default = chain, None
    else:
        k = 0
        while k < len(chain) and _bindings(em, chain[k][0], cvars, ctypes, ctx)[0]:
            k += 1
        cases = chain[:k]
        default = x
        for c, v in reversed(chain[k:]):
            default = If(c, v, default)
    if default is not None:
        emit_case(em, f, TRUE, default, ctx, blk, ind)
    for c, v in reversed(cases):
        emit_case(em, f, c, v, ctx, blk, ind)


def _bindings(
    em: ExprEmitter, cond: Expr, cvars: list[str], ctypes: dict[str, str], ctx: Ctx
) -> tuple[dict[str, Expr], list[Expr]]:
    """The CPF variables ``cond`` binds to an expression (``?x == e``) and its other
    conjuncts (with the range guards of the bindings)."""
    bound: dict[str, Expr] = {}
    rest: list[Expr] = []
    for c in conjuncts(cond):
        for v in cvars:
            if v in bound:
                continue
            b = binding_of(c, v)
            if b is not None and not (free_vars(b) & set(cvars)) and not is_stochastic(b):
                bound[v] = b
                g = _in_range_guard(b, ctypes[v], em.m, ctx.tenv)
                if g != TRUE:
                    rest.append(g)
                break
        else:
            rest.append(c)
    return bound, rest


def emit_case(
    em: ExprEmitter, f: FluentDef, cond: Expr, val: Expr, ctx: Ctx, blk: Block, ind: int
) -> None:
    """The writes of ``f``'s instances where ``cond`` holds: the instances it binds are
    indexed, the others looped over."""
    assert f.cpf is not None
    cvars = list(f.cpf.vars)
    ctypes = dict(zip(cvars, f.params, strict=True))
    bound, rest = _bindings(em, cond, cvars, ctypes, ctx)
    rest = [subst(c, bound) for c in rest]
    val = subst(val, bound)
    unbound = [v for v in cvars if v not in bound]
    outer = [c for c in rest if not (free_vars(c) & set(unbound))]
    inner = [c for c in rest if free_vars(c) & set(unbound)]
    if and_(*outer) == FALSE or and_(*inner) == FALSE:
        return
    p = bernoulli_p(val) if f.range == "bool" else None
    if p is not None and not outer and not inner and not bound and unbound:
        emit_bernoulli_loop(em, f, p, ctx, blk, ind)
        return
    if outer:
        c = em.as_bool(and_(*outer), ctx, blk_ := Block())
        blk.splice(blk_, ind)
        blk.emit(f"if {c}:", ind)
        ind += 1
    vm, te, ind = em.loops([(v, ctypes[v]) for v in unbound], blk, ind)
    ictx = ctx.child(vm, te)
    if inner:
        b = Block()
        c = em.as_bool(and_(*inner), ictx, b)
        blk.splice(b, ind)
        blk.emit(f"if {c}:", ind)
        ind += 1
    b = Block()
    code = em.as_type(val, "int", ictx, b)
    blk.splice(b, ind)
    args = []
    for v in cvars:
        if v in bound:
            args.append(em.as_type(bound[v], "int", ictx, b2 := Block()))
            blk.splice(b2, ind)
        else:
            args.append(vm[v])
    idx = em.index_code(em.g.state.base[f.name], f.params, args)
    blk.emit(f"out[{idx}] = {code}", ind)


def emit_bernoulli_loop(
    em: ExprEmitter, f: FluentDef, p: Expr, ctx: Ctx, blk: Block, ind: int
) -> None:
    """Every instance of bool fluent ``f`` ~ Bernoulli(``p``) (deterministic ``p``), with
    32-bit draws ``u32_at(x, j, n // 2)``: in place (plain form), or (fast) in two passes,
    thresholds into ``out`` then one branch-free pass over the fluent's contiguous slots
    taking the pair of draws ``(k, k + n // 2)`` from output ``k``: the same numbers."""
    assert f.cpf is not None
    cvars = list(f.cpf.vars)
    n = math.prod(em.sizes(f.params))
    m = n // 2
    base = em.g.state.base[f.name]
    x = em.new("x")
    blk.emit(f"{x} = rng[0]", ind)
    vm, te, i2 = em.loops(list(zip(cvars, f.params, strict=True)), blk, ind)
    b = Block()
    pc = em.as_type(p, "real", ctx.child(vm, te), b)
    blk.splice(b, i2)
    flat = em.index_code(0, f.params, [vm[v] for v in cvars])
    idx = em.index_code(base, f.params, [vm[v] for v in cvars])
    if not em.fast:
        blk.emit(f"out[{idx}] = np.int64(u32_at({x}, {flat}, {m}) < bern_threshold32({pc}))", i2)
    else:
        blk.emit(f"out[{idx}] = bern_threshold32({pc})", i2)
        k, z = em.new("k"), em.new("z")
        if m:
            lo, hi = (f"{base} + {k}" if base else k), f"{base + m} + {k}"
            blk.emit(f"for {k} in range({m}):", ind)
            blk.emit(f"{z} = out_at({x}, {k})", ind + 1)
            blk.emit(f"out[{lo}] = np.int64(hi32({z}) < out[{lo}])", ind + 1)
            blk.emit(f"out[{hi}] = np.int64(lo32({z}) < out[{hi}])", ind + 1)
        if n % 2:
            last = base + 2 * m
            blk.emit(f"out[{last}] = np.int64(hi32(out_at({x}, {m})) < out[{last}])", ind)
    blk.emit(f"rng[0] = skip({x}, {(n + 1) // 2})", ind)


def gen_obs_bernoulli(
    em: ExprEmitter, f: FluentDef, p: Expr, ctx: Ctx, blk: Block, ind: int
) -> None:
    """``oid`` digits of a one-parameter bool observation fluent ~ Bernoulli(``p``) with
    32-bit draws ``u32_at(x, j, n // 2)`` (as ``emit_bernoulli_loop``): in place (plain), or
    (fast) instances ``k`` and ``k + n // 2`` from output ``k`` in one loop, digits added
    at their place values (no loop-carried chain)."""
    assert f.cpf is not None
    v, ty = f.cpf.vars[0], f.params[0]
    n = math.prod(em.sizes(f.params))
    m = n // 2
    x = em.new("x")
    blk.emit(f"{x} = rng[0]", ind)

    def prob(at: str, sub: Block) -> str:
        return f"bern_threshold32({em.as_type(p, 'real', ctx.child({v: at}, {v: ty}), sub)})"

    if not em.fast:
        vm, te, i2 = em.loops([(v, ty)], blk, ind)
        b = Block()
        t = prob(vm[v], b)
        blk.splice(b, i2)
        blk.emit(f"oid = oid * 2 + np.int64(u32_at({x}, {vm[v]}, {m}) < {t})", i2)
    else:
        pw = em.tables.intern("PW", int_array([2 ** (n - 1 - q) for q in range(n)]))
        blk.emit(f"oid = oid * {2**n}", ind)
        if m:
            k, z = em.new("k"), em.new("z")
            blk.emit(f"for {k} in range({m}):", ind)
            b = Block()
            ta = prob(k, b)
            tb = prob(f"({k} + {m})", b)
            blk.splice(b, ind + 1)
            blk.emit(f"{z} = out_at({x}, {k})", ind + 1)
            blk.emit(f"oid += np.int64(hi32({z}) < {ta}) * {pw}[{k}]", ind + 1)
            blk.emit(f"oid += np.int64(lo32({z}) < {tb}) * {pw}[{k} + {m}]", ind + 1)
        if n % 2:
            b = Block()
            tc = prob(str(2 * m), b)
            blk.splice(b, ind)
            blk.emit(f"oid += np.int64(hi32(out_at({x}, {m})) < {tc}) * {pw}[{2 * m}]", ind)
    blk.emit(f"rng[0] = skip({x}, {(n + 1) // 2})", ind)


def gen_obs(
    em: ExprEmitter,
    coding: ObsCoding,
    obs: list[tuple[FluentDef, Expr | None]],
    base: Ctx,
    blk: Block,
    ind: int,
    a: ActionDef,
) -> None:
    """``oid`` = mixed radix (or hash) over the observed ground fluents in layout order."""
    if coding.hashed:  # unsigned arithmetic: signed overflow is undefined for LLVM
        blk.emit(f"hsh = np.uint64({FNV_OFFSET})", ind)
    k = 0
    for f, e in obs:
        if e is None or f.cpf is None:
            raise ModelError(f"observation fluent '{f.name}' has no CPF", f.src)
        radix, low = coding.radix[k], coding.low[k]
        k += math.prod(em.sizes(f.params))
        ctx = base.child({}, {})
        ctx.where = f"observation CPF of '{f.name}' under action '{a.name}'"
        bp = bernoulli_p(e) if f.range == "bool" else None
        if bp is not None and len(f.params) == 1 and not coding.hashed and radix == 2 and low == 0:
            gen_obs_bernoulli(em, f, bp, ctx, blk, ind)
            continue
        vm, te, i2 = em.loops(list(zip(f.cpf.vars, f.params, strict=True)), blk, ind)
        ctx = ctx.child(vm, te)
        b = Block()
        code = em.as_type(e, "int", ctx, b)
        blk.splice(b, i2)
        if coding.hashed:
            blk.emit(f"hsh = _mix(hsh, {code})", i2)
        else:
            d = code if low == 0 else f"({code} - {low})"
            blk.emit(f"oid = oid * {radix} + {d}", i2)
    if coding.hashed:
        blk.emit("oid = np.int64(hsh >> np.uint64(1))", ind)


def frame(f: FluentDef) -> Fluent:
    """The CPF that keeps every instance of ``f`` (``f'(?x) = f(?x)``)."""
    assert f.cpf is not None
    return Fluent(f.name, tuple(Var(v) for v in f.cpf.vars))


def bernoulli_p(e: Expr) -> Expr | None:
    """``p`` if ``e`` is one Bernoulli draw whatever happens: a Bernoulli, or an ``if`` tree
    with deterministic conditions and Bernoulli leaves of deterministic ``p`` (then ``p`` is
    the same tree over the leaves' probabilities); else None."""
    if isinstance(e, Bernoulli):
        return None if is_stochastic(e.p) else e.p
    if isinstance(e, If) and not is_stochastic(e.cond):
        a, b = bernoulli_p(e.then), bernoulli_p(e.else_)
        if a is not None and b is not None:
            return If(e.cond, a, b, e.src)
    return None


def _live_interms(exprs: list[Expr], ims: dict[str, tuple[FluentDef, Expr]]) -> set[str]:
    live: set[str] = set()
    todo = list(exprs)
    while todo:
        e = todo.pop()
        for x in e.walk():
            if isinstance(x, Fluent) and x.name in ims and x.name not in live:
                live.add(x.name)
                todo.append(ims[x.name][1])
    return live


def _topo(
    order: list[FluentDef], ims: dict[str, tuple[FluentDef, Expr]], live: set[str]
) -> list[FluentDef]:
    """Live intermediates so that each comes after those its CPF reads (stable by level)."""
    done: list[FluentDef] = []
    state: dict[str, int] = {}

    def visit(f: FluentDef) -> None:
        if state.get(f.name) == 2:
            return
        if state.get(f.name) == 1:
            raise ModelError(f"intermediate fluent '{f.name}' depends on itself", f.src)
        state[f.name] = 1
        if f.name in ims:
            for x in ims[f.name][1].walk():
                if isinstance(x, Fluent) and x.name in ims and x.name in live:
                    visit(ims[x.name][0])
        state[f.name] = 2
        done.append(f)

    for f in order:
        if f.name in live:
            visit(f)
    return done
