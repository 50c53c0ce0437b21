"""The body of the generated ``step``: copy ``s`` to ``out``, refuse an illegal action, then
one branch per action *schema* (never per ground action, to keep numba's compile time flat,
notes/numba.md §4) that reads the ground arguments from ``ACT_ARGS``, computes the live
intermediate fluents, writes only the state instances the schema can change (indexed writes;
loops only for CPF cases that bind no instance), the observation id and the reward; then goal
and terminal on ``s'``."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from rospomdp.compile.codegen.emit import Block, Ctx, cast, ident, int_array, lit
from rospomdp.compile.codegen.exprtypes import fluent_type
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


def step_body(em: ExprEmitter, schemas: list[ActionDef], act_schema: list[int]) -> Block:
    """The statements of ``step(s, a, out, rng)``."""
    m = em.m
    st = Block()
    st.emit(f"for i in range({em.g.state.size}):")
    st.emit("out[i] = s[i]", 1)
    st.emit("if not _legal(s, a):")
    st.emit(f"return np.int64(-1), {lit(float(m.invalid_penalty))}, False", 1)
    st.emit("sch = ACT_SCHEMA[a]")
    st.emit("oid = np.int64(0)")
    st.emit("r = 0.0")
    branches: list[tuple[int, Block]] = []
    em.in_step = True
    for si, a in enumerate(schemas):
        if si not in act_schema:
            continue
        b = Block()
        schema_branch(em, a, si, b, 0)
        if not b.lines:
            b.emit("pass")
        branches.append((si, b))
    em.in_step = False
    for bm, base, cnt in em.bitmasks.values():  # bit j = instance j is true in ``s``
        st.emit(f"{bm} = np.int64(0)")
        st.emit(f"for jm in range({cnt}):")
        st.emit(f"{bm} |= np.int64(s[{f'{base} + jm' if base else 'jm'}] != 0) << jm", 1)
    for si, b in branches:
        st.emit(f"{'if' if si == min(act_schema) else 'elif'} sch == {si}:")
        st.splice(b, 1)
    st.emit("done = False")
    after = Ctx({}, {}, cur="out", primed="out", where="goal")
    if m.goal is not None:
        ge = spec(em, m.goal.condition, None, {})
        b = Block()
        c = em.as_bool(ge, after, b)
        st.splice(b, 0)
        st.emit(f"if {c}:")
        st.emit(f"r += {lit(float(m.goal.reward))}", 1)
        st.emit("done = True", 1)
    if m.terminal is not None:
        after.where = "terminal condition"
        te = spec(em, m.terminal, None, {})
        b = Block()
        c = em.as_bool(te, after, b)
        st.splice(b, 0)
        st.emit(f"if {c}:")
        st.emit("done = True", 1)
    st.emit("return oid, r, done")
    return st


def schema_branch(em: ExprEmitter, a: ActionDef, si: int, blk: Block, ind: int) -> None:
    """The body of schema ``a``'s (index ``si``) branch in ``step``."""
    penv = schema_env(a)
    vars_ = {param_var(k): f"p{k}" for k in range(len(a.params))}
    for k in range(len(a.params)):
        blk.emit(f"p{k} = ACT_ARGS[a, {k}]", ind)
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
    interm_names: dict[str, str] = {}
    base_ctx = Ctx(vars_, dict(penv), interm=interm_names)
    for f in _topo(interm_order(em), ims, live):
        if f.cpf is None:
            raise ModelError(f"intermediate fluent '{f.name}' has no CPF", f.src)
        e = ims[f.name][1]
        ctx = base_ctx.child({}, {})
        ctx.primed = None
        ctx.where = f"intermediate fluent '{f.name}' under action '{a.name}'"
        tt = fluent_type(f)
        if not f.params:
            b = Block()
            code = em.as_type(e, tt, ctx, b)
            blk.splice(b, ind)
            name = f"b{si}_{ident(f.name)}"
            blk.emit(f"{name} = {code}", ind)
        elif not is_stochastic(e) and not any(isinstance(x, Fluent) and x.primed for x in e.walk()):
            # deterministic: expand at each read instead of filling an array (no
            # allocation, so the step can run without reference counting)
            base_ctx.macros[f.name] = (f.cpf.vars, e)
            continue
        else:
            name = f"b{si}_I{len(interm_names)}"
            n = math.prod(em.sizes(f.params))
            dt = "np.float64" if tt == "real" else "np.int64"
            blk.emit(f"{name} = np.empty({n}, dtype={dt})", ind)
            em.allocates = True
            vm, te, i2 = em.loops(list(zip(f.cpf.vars, f.params, strict=True)), blk, ind)
            b = Block()
            code = em.gen(e, ctx.child(vm, te), b)
            blk.splice(b, i2)
            idx = em.index_code(0, f.params, [vm[v] for v in f.cpf.vars])
            blk.emit(
                f"{name}[{idx}] = {cast(code, em.etype(e), 'real' if tt == 'real' else 'int')}",
                i2,
            )
        interm_names[f.name] = name
    for f, e in nxt:
        ctx = base_ctx.child({}, {})
        ctx.primed = None
        ctx.where = f"next-state CPF of '{f.name}' under action '{a.name}'"
        gen_writes(em, f, e, ctx, blk, ind)
    gen_obs(em, coding, obs, base_ctx, blk, ind, a)
    ctx = base_ctx.child({}, {})
    ctx.where = f"reward under action '{a.name}'"
    b = Block()
    code = em.as_type(reward, "real", ctx, b)
    blk.splice(b, ind)
    blk.emit(f"r = {code}", ind)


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
