"""``ExprEmitter``: an expression of the model as generated code (statements it needs go to a
``Block`` first, its value is returned as code text), and the per-module state that emission
shares: constant tables, bit masks, temporaries and options."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from rospomdp.compile.codegen import aggregates
from rospomdp.compile.codegen.emit import (
    ARITH,
    COMPARE_OPS,
    INFIX,
    RAW,
    REAL_FUNCS,
    SAFE_OPS,
    Block,
    Ctx,
    cast,
    float_array,
    int_array,
    join_types,
    lit,
)
from rospomdp.compile.codegen.exprtypes import expr_type
from rospomdp.compile.codegen.tables import NOT_CONSTANT, ConstTables, const_value
from rospomdp.compile.lower import free_vars, freshen, subst
from rospomdp.errors import ModelError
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
    Obj,
    Op,
    Uniform,
    Var,
    by_node,
    is_stochastic,
    to_text,
)
from rospomdp.model.pomdp import Model

#: Largest lookup table built for a constant aggregate (entries).
TABLE_LIMIT = 1 << 16
#: longest pair of ``if`` arms (code characters) computed both, branch-free, by ``select``
SELECT_LIMIT = 240


class ExprEmitter:
    """Generates the code of expressions for one model (one instance per generated module)."""

    def __init__(self, model: Model, sparse: bool = True, fast: bool = True):
        self.m = model
        self.g = model.grounding
        #: two-pass Bernoulli writes, counter-based observation draws, fastmath step, bit masks
        self.fast = fast
        #: iterate constant-guarded aggregates over the tuples where the guard holds
        self.sparse = sparse
        #: generating ``step``'s schema branches (where ``s`` is fixed: bit masks may be used)
        self.in_step = False
        #: bool state fluent -> (local name, base, count) of its bit mask over ``s``
        self.bitmasks: dict[str, tuple[str, int, int]] = {}
        self.guard_memo: dict[tuple[Any, ...], list[list[tuple[int, ...]]] | None] = {}
        self.csr_names: dict[tuple[Any, ...], tuple[str, str]] = {}
        self.tables = ConstTables(model)
        #: the generated code allocates arrays (parametric intermediates), so it needs numba's
        #: reference counting; otherwise every function is compiled with ``_nrt=False``, which
        #: drops the atomic incref/decref of ``out`` and ``rng`` on each call (~2x faster step)
        self.allocates = False
        self.tmp = 0

    # ---- helpers ---------------------------------------------------------------------------
    def new(self, stem: str = "t") -> str:
        self.tmp += 1
        return f"{stem}{self.tmp}"

    def sizes(self, params: tuple[str, ...]) -> list[int]:
        return [len(self.m.types[t].objects) for t in params]

    def index_code(self, base: int, params: tuple[str, ...], args: list[str]) -> str:
        """Row-major flat index ``base + sum(arg * stride)``, constants folded."""
        sizes = self.sizes(params)
        strides = [math.prod(sizes[k + 1 :]) for k in range(len(sizes))]
        const = base
        parts = []
        for a, st in zip(args, strides, strict=True):
            if a.lstrip("-").isdigit():
                const += int(a) * st
            else:
                parts.append(a if st == 1 else f"{a} * {st}")
        if not parts:
            return str(const)
        return " + ".join(([str(const)] if const else []) + parts)

    def etype(self, e: Expr) -> str:
        return expr_type(self.m, e)

    def err(self, msg: str, e: Expr, ctx: Ctx) -> ModelError:
        where = f" (in {ctx.where})" if ctx.where else ""
        return ModelError(f"cannot compile {to_text(e)}: {msg}{where}", getattr(e, "src", None))

    def loops(
        self, vars_: list[tuple[str, str]], blk: Block, indent: int
    ) -> tuple[dict[str, str], dict[str, str], int]:
        """Emit nested ``for`` headers over typed variables; returns (vars, tenv, indent)."""
        vm, te = {}, {}
        for v, t in vars_:
            lv = self.new("i")
            blk.emit(f"for {lv} in range({len(self.m.types[t].objects)}):", indent)
            indent += 1
            vm[v] = lv
            te[v] = t
        return vm, te, indent

    # ---- expressions -----------------------------------------------------------------------
    def gen(self, e: Expr, ctx: Ctx, blk: Block) -> str:
        """Code of ``e``'s value; statements it needs go to ``blk`` first."""
        return _GEN[type(e)](self, e, ctx, blk)

    def as_bool(self, e: Expr, ctx: Ctx, blk: Block) -> str:
        return cast(self.gen(e, ctx, blk), self.etype(e), "bool")

    def as_type(self, e: Expr, to: str, ctx: Ctx, blk: Block) -> str:
        return cast(self.gen(e, ctx, blk), self.etype(e), to)

    def _var(self, e: Var, ctx: Ctx, blk: Block) -> str:
        if e.name not in ctx.vars:
            raise self.err(f"variable {e.name} is not bound here", e, ctx)
        return ctx.vars[e.name]

    def _action(self, e: Action, ctx: Ctx, blk: Block) -> str:
        raise self.err("action fluent outside an action's context", e, ctx)

    def _fluent_or_macro(self, e: Fluent, ctx: Ctx, blk: Block) -> str:
        if e.name in ctx.macros:
            mvars, body = ctx.macros[e.name]
            self.tmp += 1
            body = freshen(body, f"m{self.tmp}")  # no capture of the arguments' variables
            x = subst(body, dict(zip(mvars, e.args, strict=True)))
            return cast(self.gen(x, ctx, blk), self.etype(x), self.etype(e))
        return self.gen_fluent(e, ctx, blk)

    def gen_fluent(self, e: Fluent, ctx: Ctx, blk: Block) -> str:
        f = self.m.fluents.get(e.name)
        if f is None:
            raise self.err("undefined fluent", e, ctx)
        if len(e.args) != len(f.params):
            raise self.err(f"'{f.name}' takes {len(f.params)} argument(s)", e, ctx)
        args = [self.as_type(a, "int", ctx, blk) for a in e.args]
        if f.kind == "state":
            arr = ctx.cur
            if e.primed:
                if ctx.primed is None:
                    raise self.err("a primed (next-state) fluent cannot be read here", e, ctx)
                arr = ctx.primed
            code = f"{arr}[{self.index_code(self.g.state.base[f.name], f.params, args)}]"
        elif f.kind == "nonfluent":
            code = f"{self.tables.nonfluent(f)}[{self.index_code(0, f.params, args)}]"
        elif f.kind == "interm":
            name = ctx.interm.get(f.name)
            if name is None:
                raise self.err("intermediate fluent not available here", e, ctx)
            if not f.params:
                return name
            code = f"{name}[{self.index_code(0, f.params, args)}]"
        else:
            raise self.err(f"{f.kind} fluent cannot be read here", e, ctx)
        return f"({code} != 0)" if f.range == "bool" else code

    def gen_if(self, e: If, ctx: Ctx, blk: Block) -> str:
        if (
            isinstance(e.then, Bernoulli)
            and isinstance(e.else_, Bernoulli)
            and not (is_stochastic(e.cond) or is_stochastic(e.then.p) or is_stochastic(e.else_.p))
        ):
            # one draw either way: the same stream, and a select instead of a branch
            return self.gen(Bernoulli(If(e.cond, e.then.p, e.else_.p), e.src), ctx, blk)
        c = self.as_bool(e.cond, ctx, blk)
        tt = self.etype(e)
        bt, bf = Block(), Block()
        ct = self.as_type(e.then, tt, ctx, bt)
        cf = self.as_type(e.else_, tt, ctx, bf)
        if not bt.lines and not bf.lines:
            if self.fast and speculable(e.then, ct) and speculable(e.else_, cf):
                return f"select({c}, {ct}, {cf})"  # both computed: no branch to mispredict
            return f"({ct} if {c} else {cf})"
        t = self.new()
        blk.emit(f"if {c}:")
        blk.splice(bt, 1)
        blk.emit(f"{t} = {ct}", 1)
        blk.emit("else:")
        blk.splice(bf, 1)
        blk.emit(f"{t} = {cf}", 1)
        return t

    def _agg(self, e: Agg, ctx: Ctx, blk: Block) -> str:
        tab = self.tabulate(e, ctx)
        return tab if tab is not None else aggregates.gen_agg(self, e, ctx, blk)

    def _bernoulli(self, e: Bernoulli, ctx: Ctx, blk: Block) -> str:
        p = self.gen(e.p, ctx, blk)
        t = self.new()
        blk.emit(f"{t} = rand01(rng) < {p}")
        return t

    def _normal(self, e: Normal, ctx: Ctx, blk: Block) -> str:
        mu = self.gen(e.mean, ctx, blk)
        var = self.gen(e.var, ctx, blk)
        t = self.new()
        blk.emit(f"{t} = {mu} + math.sqrt({var}) * _randn(rng)")
        return t

    def _uniform(self, e: Uniform, ctx: Ctx, blk: Block) -> str:
        lo = self.gen(e.low, ctx, blk)
        hi = self.gen(e.high, ctx, blk)
        t = self.new()
        blk.emit(f"{t} = {lo} + ({hi} - {lo}) * rand01(rng)")
        return t

    def gen_op(self, e: Op, ctx: Ctx, blk: Block) -> str:
        op = e.op
        if op in ("and", "or"):
            return self.gen_logic(op, list(e.args), ctx, blk)
        if op == "=>":
            return self.gen_logic("or", [Op("not", (e.args[0],)), e.args[1]], ctx, blk)
        if op == "not":
            return f"(not {self.as_bool(e.args[0], ctx, blk)})"
        if op == "<=>":
            return f"({self.as_bool(e.args[0], ctx, blk)} == {self.as_bool(e.args[1], ctx, blk)})"
        if op == "/" and self.fast:
            rcp = self.reciprocal(e.args[1], ctx)
            if rcp is not None:  # no division (and no zero check) on every step
                return f"({self.as_type(e.args[0], 'real', ctx, blk)} * {rcp})"
        types = [self.etype(a) for a in e.args]
        codes = [self.gen(a, ctx, blk) for a in e.args]
        if op in COMPARE_OPS:
            t = join_types(types[0], types[1])
            if t == "bool" and op in ("==", "!="):
                return f"({codes[0]} {op} {codes[1]})"
            a, b = (cast(c, ty, join_types(t, "int")) for c, ty in zip(codes, types, strict=True))
            return f"({a} {op} {b})"
        if op in INFIX or op in ARITH:
            t = "int"
            for ty in types:
                t = join_types(t, ty)
            cs = [cast(c, ty, t) for c, ty in zip(codes, types, strict=True)]
            if op in INFIX:
                return "(" + INFIX[op].join(cs) + ")"
            return ARITH[op].format(*cs)
        if op in REAL_FUNCS:
            return REAL_FUNCS[op].format(
                *(cast(c, ty, "real") for c, ty in zip(codes, types, strict=True))
            )
        if op in RAW:
            return RAW[op].format(*codes)
        raise self.err(f"unknown operator '{op}'", e, ctx)

    def gen_logic(self, op: str, args: list[Expr], ctx: Ctx, blk: Block) -> str:
        """Short-circuit and/or; falls back to statements when an operand needs them."""
        joiner = " and " if op == "and" else " or "
        codes: list[str] = []
        t: str | None = None
        for a in args:
            sub = Block()
            c = self.as_bool(a, ctx, sub)
            if t is None and not sub.lines:
                codes.append(c)
                continue
            if t is None:
                t = self.new()
                blk.emit(f"{t} = {joiner.join(codes) if codes else lit(op == 'and')}")
            blk.emit(f"if {t}:" if op == "and" else f"if not {t}:")
            blk.splice(sub, 1)
            blk.emit(f"{t} = {c}", 1)
        if t is not None:
            return t
        return "(" + joiner.join(codes) + ")"

    def gen_discrete(self, e: Discrete, ctx: Ctx, blk: Block) -> str:
        """One uniform draw compared with the cumulative probabilities."""
        tt = self.etype(e)
        u, t = self.new("u"), self.new()
        probs = [p for _, p in e.outcomes]
        if all(isinstance(p, Const) for p in probs):
            acc, cums = 0.0, []
            for p in probs:
                acc += float(p.value)  # type: ignore[attr-defined]
                cums.append(lit(acc))
        else:
            cums = []
            prev = None
            for p in probs:
                pc = self.as_type(p, "real", ctx, blk)
                c = self.new("c")
                blk.emit(f"{c} = {pc}" if prev is None else f"{c} = {prev} + {pc}")
                cums.append(c)
                prev = c
        blk.emit(f"{u} = rand01(rng)")
        vals = []
        for v, _ in e.outcomes:
            sub = Block()
            vals.append((sub, self.as_type(v, tt, ctx, sub)))
        n = len(vals)
        if all(not sub.lines for sub, _ in vals):
            for k, (_, vc) in enumerate(vals):
                if k == n - 1:
                    blk.emit("else:" if n > 1 else "if True:")
                else:
                    blk.emit(f"{'if' if k == 0 else 'elif'} {u} < {cums[k]}:")
                blk.emit(f"{t} = {vc}", 1)
            return t
        ind = 0
        for k, (sub, vc) in enumerate(vals):
            if k < n - 1:
                blk.emit(f"if {u} < {cums[k]}:", ind)
                blk.splice(sub, ind + 1)
                blk.emit(f"{t} = {vc}", ind + 1)
                blk.emit("else:", ind)
                ind += 1
            else:
                blk.splice(sub, ind)
                blk.emit(f"{t} = {vc}", ind)
        return t

    # ---- constants known at generation time -------------------------------------------------
    def tabulate(self, e: Agg, ctx: Ctx) -> str | None:
        """An aggregate over constants only (non-fluents, its variables, the enclosing loop
        variables) becomes a lookup table built at generation time (e.g. a node's degree in
        sysadmin), instead of a loop run on every step."""
        if is_stochastic(e):
            return None
        got = self.const_table(e, ctx)
        if got is None:
            return None
        vals, index = got
        tt = self.etype(e)
        text = float_array(vals) if tt == "real" else int_array([int(v) for v in vals])
        code = f"{self.tables.intern('TAB', text)}[{index}]"
        return f"({code} != 0)" if tt == "bool" else code

    def const_table(self, e: Expr, ctx: Ctx) -> tuple[list[Any], str] | None:
        """The values of a state-free ``e`` over every binding of its free variables (all
        enclosing loop variables) and the index expression of the current binding; None when
        ``e`` reads state or actions, a variable is not a loop variable, the table would be
        too big, or a value cannot be computed."""
        for x in e.walk():
            if isinstance(x, Action):
                return None
            if isinstance(x, Fluent) and self.m.fluents[x.name].kind != "nonfluent":
                return None
        free = sorted(free_vars(e))
        if any(v not in ctx.tenv or v not in ctx.vars for v in free):
            return None
        types = tuple(ctx.tenv[v] for v in free)
        if math.prod(self.sizes(types)) > TABLE_LIMIT:
            return None
        vals = []
        for combo in self.m.ground_args(types):
            try:
                vals.append(const_value(self.m, e, dict(zip(free, combo, strict=True))))
            except NOT_CONSTANT:
                return None
        return vals, self.index_code(0, types, [ctx.vars[v] for v in free])

    def reciprocal(self, den: Expr, ctx: Ctx) -> str | None:
        """``1 / den`` as a lookup table when ``den`` depends only on constants and enclosing
        loop variables and is never zero (e.g. ``1 + degree(?x)``); None otherwise."""
        if is_stochastic(den) or not free_vars(den):
            return None
        got = self.const_table(den, ctx)
        if got is None:
            return None
        vals, index = got
        try:
            dens = [float(v) for v in vals]
        except (TypeError, ValueError, OverflowError):
            return None
        if any(v == 0.0 or not math.isfinite(v) for v in dens):
            return None
        return f"{self.tables.intern('RCP', float_array([1.0 / v for v in dens]))}[{index}]"


_GEN: dict[type[Expr], Callable[[ExprEmitter, Any, Ctx, Block], str]] = by_node(
    "codegen",
    {
        Const: lambda em, e, ctx, blk: lit(e.value),
        Var: ExprEmitter._var,
        Obj: lambda em, e, ctx, blk: str(em.m.types[e.type].index(e.name)),
        Fluent: ExprEmitter._fluent_or_macro,
        Action: ExprEmitter._action,
        Op: ExprEmitter.gen_op,
        If: ExprEmitter.gen_if,
        Agg: ExprEmitter._agg,
        Bernoulli: ExprEmitter._bernoulli,
        Discrete: ExprEmitter.gen_discrete,
        Normal: ExprEmitter._normal,
        Uniform: ExprEmitter._uniform,
    },
)


def speculable(e: Expr, code: str) -> bool:
    """Whether an ``if`` arm may be computed even where its condition is false: no draws, no
    operation that can fail or fault (division, modulo, powers, logs, roots; fluent reads at
    computed indices), and short (``SELECT_LIMIT``)."""
    if len(code) > SELECT_LIMIT // 2 or is_stochastic(e):
        return False
    for x in e.walk():
        if isinstance(x, Op) and x.op not in SAFE_OPS:
            return False
        if isinstance(x, Fluent | Action) and not all(isinstance(a, Var | Obj) for a in x.args):
            return False
        if isinstance(x, Discrete | Normal | Uniform | Bernoulli):
            return False
    return not any(tok in code for tok in (" / ", " // ", " % ", " ** ", "math."))
