"""Model -> Python source text of numba functions ``step``, ``legal`` and ``init``.

Layout of the generated ``step`` (one branch per action *schema*, never per ground action, to
keep numba's compile time flat, notes/numba.md §4): legality from a per-ground-action literal
table (fallback: the schema's specialised precondition), copy ``s`` to ``out``, then in the
schema's branch read the ground arguments from ``ACT_ARGS``, compute the live intermediate
fluents, write only the state instances the schema can change (indexed writes; loops only for
CPF cases that bind no instance), compute the observation id and the reward; then goal and
terminal on ``s'``. Observation ids are mixed radix over the fluents the action observes
(``ActionDef.observes``; all observation fluents when None), or a 63-bit hash when that would
not fit (see ``ObsCoding``). Aggregates whose body has a part known at generation time (a
non-fluent guard) iterate only the tuples where it holds (``Codegen.try_sparse``).

Bernoulli loops (every instance of a bool fluent whose CPF is one draw with deterministic
``p``: state CPFs, one-parameter observation CPFs) take 32-bit draws, two per SplitMix64
output (``rng.u32_at``, ``bern_threshold32``), in both forms. The fast form (``fast=True``,
the default; ``fast=False`` is the plain reference for tests) writes state Bernoulli loops in
two passes (thresholds into ``out``, then one branch-free, vectorisable pass taking instances
``k`` and ``k + n // 2`` from output ``k``), takes observation Bernoulli loops the same way
with digits added at place values (no loop-carried chain), counts small bool fluents over
constant sets as ``popcount`` of bit masks (``try_bitmask``), multiplies by reciprocal tables
instead of dividing by never-zero constants, computes short safe ``if`` arms both and
``select``s, and compiles ``step`` with ``fastmath={'reassoc', 'nsz'}`` (sums vectorise). Both
forms draw the same numbers: results agree step for step, floats up to that rounding.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rospomdp.compile.lower import (
    TypeEnv,
    _in_range_guard,
    binding_of,
    conjuncts,
    disjuncts,
    free_vars,
    freshen,
    param_var,
    schema_env,
    simplify,
    specialise,
    subst,
)
from rospomdp.errors import ModelError, did_you_mean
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
from rospomdp.model.ground import value_count
from rospomdp.model.pomdp import ActionDef, Assignment, FluentDef, GroundKey, Model
from rospomdp.model.simplify import apply_op, partial_eval

#: Bump when the generated code's meaning changes; the hashes of this package's sources are
#: mixed in as well (``generator_hash``), so edits invalidate the disk cache (pitfall g).
GENERATOR_VERSION = "3"  # 2: sparse iteration of constant-guarded aggregates; 3: fast draws

_HASH_SOURCES = ("codegen.py", "lower.py", "rng.py", "api.py", "bits.py")

#: Largest lookup table built for a constant aggregate (entries).
TABLE_LIMIT = 1 << 16
#: Largest (outer binding x aggregate tuple) space searched for a constant guard's lists.
SPARSE_LIMIT = 1 << 18
#: A guard with no outer variables that holds for at most this many tuples is unrolled.
UNROLL_LIMIT = 8
#: A bool fluent with at most this many instances can be a one-word bit mask (fast form).
MASK_LIMIT = 63
#: Observation ids are mixed radix while the product of radices stays below this.
RADIX_LIMIT = 1 << 62
#: floating-point freedom of the fast ``step``: reassociation (so sums vectorise), no signed
#: zeros; no "finite math" assumptions (NaN/inf still behave)
_FASTMATH = ", fastmath={'reassoc', 'nsz'}"
_FNV_PRIME = 0x100000001B3
_FNV_OFFSET = 0x4BF29CE484222325  # < 2**63 (numba: uint64 literals turn float)


def generator_hash() -> str:
    """A hash of the code generator's own sources (part of every cache key)."""
    import numba

    h = hashlib.sha256(GENERATOR_VERSION.encode())
    here = Path(__file__).parent
    for name in _HASH_SOURCES:
        h.update((here / name).read_bytes())
    h.update(numba.__version__.encode())
    return h.hexdigest()[:16]


def obs_hash(values: list[int]) -> int:
    """The 63-bit hash id of an observation vector (same arithmetic as the generated code)."""
    h = _FNV_OFFSET
    for v in values:
        h = ((h ^ (int(v) & 0xFFFFFFFFFFFFFFFF)) * _FNV_PRIME) & 0xFFFFFFFFFFFFFFFF
    return h >> 1


# --------------------------------------------------------------------------------------------
# observation coding (shared with the Python-side decoder)


@dataclass(frozen=True)
class ObsCoding:
    """How one action schema's observation becomes an int id.

    ``keys`` are the observed ground observation fluents in layout order; ``radix``/``low``
    give each one's value count and lowest value. ``hashed`` ids are ``obs_hash`` of the
    values (used when the radix product would not fit in 62 bits or a fluent is unbounded):
    they can be computed from a symbol but not decoded back without a side table.
    """

    keys: tuple[GroundKey, ...]
    fluents: tuple[str, ...]
    radix: tuple[int, ...]
    low: tuple[int, ...]
    hashed: bool
    short: bool  # a single ground fluent named by ``observes``: symbol = its value's name


def obs_coding(model: Model, a: ActionDef) -> ObsCoding:
    obs_defs = model.fluents_of("observ")
    names = [f.name for f in obs_defs]
    if a.observes is None:
        chosen = names
    else:
        for nm in a.observes:
            if nm not in names:
                raise ModelError(
                    f"action '{a.name}' observes '{nm}', which is not an observation fluent",
                    a.src,
                    did_you_mean(nm, names),
                )
        chosen = [n for n in names if n in a.observes]
    keys = tuple(k for k in model.grounding.observ.keys if k[0] in chosen)
    radix: list[int] = []
    low: list[int] = []
    hashed = False
    total = 1
    for k in keys:
        f = model.fluents[k[0]]
        if f.range == "real":
            raise ModelError(
                f"observation fluent '{f.name}' is real-valued: a compiled model "
                "needs discrete observations",
                f.src,
            )
        n = value_count(model, f)
        lo = f.bounds[0] if (f.range == "int" and f.bounds is not None) else 0
        if n is None:
            hashed = True
            n = 0
        radix.append(n)
        low.append(lo)
        total *= max(n, 1)
    if total >= RADIX_LIMIT:
        hashed = True
    short = a.observes is not None and len(keys) == 1
    return ObsCoding(keys, tuple(chosen), tuple(radix), tuple(low), hashed, short)


# --------------------------------------------------------------------------------------------
# source building


class Block:
    """Lines of code with relative indentation."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def emit(self, text: str, indent: int = 0) -> None:
        self.lines.append("    " * indent + text)

    def splice(self, other: Block, indent: int) -> None:
        self.lines.extend("    " * indent + line for line in other.lines)

    def text(self, indent: int) -> str:
        return "".join("    " * indent + line + "\n" for line in self.lines)


@dataclass
class Ctx:
    """What names mean inside one generated expression."""

    vars: dict[str, str]
    tenv: dict[str, str]
    cur: str = "s"  # array read by unprimed state fluents
    primed: str | None = "out"  # array read by primed state fluents (None: refused)
    interm: dict[str, str] = field(default_factory=dict)  # interm name -> local / array name
    where: str = ""
    #: deterministic parametric intermediates, expanded where they are read: (vars, CPF)
    macros: dict[str, tuple[tuple[str, ...], Expr]] = field(default_factory=dict)

    def child(self, vars_: dict[str, str], tenv: dict[str, str]) -> Ctx:
        return Ctx(
            {**self.vars, **vars_},
            {**self.tenv, **tenv},
            self.cur,
            self.primed,
            self.interm,
            self.where,
            self.macros,
        )


def _lit(v: bool | int | float) -> str:
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, int):
        return str(v)
    if math.isnan(v):
        return "np.nan"
    if math.isinf(v):
        return "np.inf" if v > 0 else "(-np.inf)"
    return repr(float(v))


def _join(a: str, b: str) -> str:
    order = {"bool": 0, "int": 1, "real": 2}
    return a if order[a] >= order[b] else b


def _cast(code: str, frm: str, to: str) -> str:
    if frm == to:
        return code
    if code in ("True", "False"):
        return {"int": {"True": "1", "False": "0"}, "real": {"True": "1.0", "False": "0.0"}}[to][
            code
        ]
    if to == "int":
        return f"np.int64({code})"
    if to == "real":
        return f"np.float64({code})"
    return f"({code} != 0)"


_ARITH = ("+", "-", "*", "neg", "min", "max", "abs", "pow", "mod", "div")
_CMP = ("==", "!=", "<", "<=", ">", ">=")


class Codegen:
    """Generates the module text for one model."""

    def __init__(self, model: Model, sparse: bool = True, fast: bool = True):
        self.m = model
        #: two-pass Bernoulli writes, counter-based observation draws, fastmath step, bit masks
        self.fast = fast
        #: generating ``step``'s schema branches (where ``s`` is fixed: bit masks may be used)
        self.in_step = False
        #: bool state fluent -> (local name, base, count) of its bit mask over ``s``
        self.bitmasks: dict[str, tuple[str, int, int]] = {}
        #: iterate constant-guarded aggregates over the tuples where the guard holds
        self.sparse = sparse
        self.guard_memo: dict[tuple[Any, ...], list[list[tuple[int, ...]]] | None] = {}
        self.csr_names: dict[tuple[Any, ...], tuple[str, str]] = {}
        self.g = model.grounding
        self.tmp = 0
        self.nf_tables: dict[str, str] = {}  # nonfluent name -> table name
        self.tables: dict[str, str] = {}  # tabulated constant aggregates: name -> array text
        #: the generated code allocates arrays (parametric intermediates), so it needs numba's
        #: reference counting; otherwise every function is compiled with ``_nrt=False``, which
        #: drops the atomic incref/decref of ``out`` and ``rng`` on each call (~2x faster step)
        self.allocates = False
        self.schemas = list(model.actions.values())
        self.schema_index = {a.name: i for i, a in enumerate(self.schemas)}
        for f in model.fluents.values():
            if f.kind == "state" and f.range == "real":
                raise ModelError(
                    f"state fluent '{f.name}' is real-valued: the compiled state is "
                    "an int64 vector (use int or bool)",
                    f.src,
                )
            if f.kind == "state" and f.range not in ("bool", "int") and f.range not in model.types:
                raise ModelError(f"state fluent '{f.name}' has unknown range '{f.range}'", f.src)

    # ---- helpers ---------------------------------------------------------------------------
    def new(self, stem: str = "t") -> str:
        self.tmp += 1
        return f"{stem}{self.tmp}"

    def sizes(self, params: tuple[str, ...]) -> list[int]:
        return [len(self.m.types[t].objects) for t in params]

    def index_code(self, base: int, params: tuple[str, ...], args: list[str]) -> str:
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

    def frange_type(self, f: FluentDef) -> str:
        if f.range == "bool":
            return "bool"
        if f.range == "real":
            return "real"
        return "int"

    def etype(self, e: Expr) -> str:
        if isinstance(e, Const):
            return (
                "bool"
                if isinstance(e.value, bool)
                else ("int" if isinstance(e.value, int) else "real")
            )
        if isinstance(e, Var | Obj):
            return "int"
        if isinstance(e, Fluent):
            return self.frange_type(self.m.fluents[e.name])
        if isinstance(e, Op):
            if e.op in ("and", "or", "not", "=>", "<=>") or e.op in _CMP:
                return "bool"
            if e.op in ("/", "exp", "ln", "sqrt"):
                return "real"
            if e.op in ("floor", "ceil", "round", "sgn"):
                return "int"
            t = "int"
            for a in e.args:
                if self.etype(a) == "real":
                    t = "real"
            return t
        if isinstance(e, If):
            return _join(self.etype(e.then), self.etype(e.else_))
        if isinstance(e, Agg):
            if e.op in ("exists", "forall"):
                return "bool"
            t = self.etype(e.body)
            return "int" if t == "bool" else t
        if isinstance(e, Bernoulli):
            return "bool"
        if isinstance(e, Discrete):
            t = "bool"
            for v, _ in e.outcomes:
                t = _join(t, self.etype(v))
            return t
        return "real"

    def err(self, msg: str, e: Expr, ctx: Ctx) -> ModelError:
        where = f" (in {ctx.where})" if ctx.where else ""
        return ModelError(f"cannot compile {to_text(e)}: {msg}{where}", getattr(e, "src", None))

    # ---- expressions -----------------------------------------------------------------------
    def gen(self, e: Expr, ctx: Ctx, blk: Block) -> str:
        """Code of ``e``'s value; statements it needs go to ``blk`` first."""
        if isinstance(e, Const):
            return _lit(e.value)
        if isinstance(e, Var):
            if e.name not in ctx.vars:
                raise self.err(f"variable {e.name} is not bound here", e, ctx)
            return ctx.vars[e.name]
        if isinstance(e, Obj):
            return str(self.m.types[e.type].index(e.name))
        if isinstance(e, Fluent):
            if e.name in ctx.macros:
                mvars, body = ctx.macros[e.name]
                self.tmp += 1
                body = freshen(body, f"m{self.tmp}")  # no capture of the arguments' variables
                x = subst(body, dict(zip(mvars, e.args, strict=True)))
                return _cast(self.gen(x, ctx, blk), self.etype(x), self.etype(e))
            return self.gen_fluent(e, ctx, blk)
        if isinstance(e, Action):
            raise self.err("action fluent outside an action's context", e, ctx)
        if isinstance(e, Op):
            return self.gen_op(e, ctx, blk)
        if isinstance(e, If):
            if (
                isinstance(e.then, Bernoulli)
                and isinstance(e.else_, Bernoulli)
                and not (
                    is_stochastic(e.cond) or is_stochastic(e.then.p) or is_stochastic(e.else_.p)
                )
            ):
                # one draw either way: the same stream, and a select instead of a branch
                return self.gen(Bernoulli(If(e.cond, e.then.p, e.else_.p), e.src), ctx, blk)
            c = self.as_bool(e.cond, ctx, blk)
            tt = self.etype(e)
            bt, bf = Block(), Block()
            ct = _cast(self.gen(e.then, ctx, bt), self.etype(e.then), tt)
            cf = _cast(self.gen(e.else_, ctx, bf), self.etype(e.else_), tt)
            if not bt.lines and not bf.lines:
                if self.fast and _speculable(e.then, ct) and _speculable(e.else_, cf):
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
        if isinstance(e, Agg):
            tab = self.tabulate(e, ctx)
            return tab if tab is not None else self.gen_agg(e, ctx, blk)
        if isinstance(e, Bernoulli):
            p = self.gen(e.p, ctx, blk)
            t = self.new()
            blk.emit(f"{t} = rand01(rng) < {p}")
            return t
        if isinstance(e, Discrete):
            return self.gen_discrete(e, ctx, blk)
        if isinstance(e, Normal):
            mu = self.gen(e.mean, ctx, blk)
            var = self.gen(e.var, ctx, blk)
            t = self.new()
            blk.emit(f"{t} = {mu} + math.sqrt({var}) * _randn(rng)")
            return t
        if isinstance(e, Uniform):
            lo = self.gen(e.low, ctx, blk)
            hi = self.gen(e.high, ctx, blk)
            t = self.new()
            blk.emit(f"{t} = {lo} + ({hi} - {lo}) * rand01(rng)")
            return t
        raise self.err(f"unsupported node {type(e).__name__}", e, ctx)

    def as_bool(self, e: Expr, ctx: Ctx, blk: Block) -> str:
        return _cast(self.gen(e, ctx, blk), self.etype(e), "bool")

    def gen_fluent(self, e: Fluent, ctx: Ctx, blk: Block) -> str:
        f = self.m.fluents.get(e.name)
        if f is None:
            raise self.err("undefined fluent", e, ctx)
        if len(e.args) != len(f.params):
            raise self.err(f"'{f.name}' takes {len(f.params)} argument(s)", e, ctx)
        args = [_cast(self.gen(a, ctx, blk), self.etype(a), "int") for a in e.args]
        if f.kind == "state":
            arr = ctx.cur
            if e.primed:
                if ctx.primed is None:
                    raise self.err("a primed (next-state) fluent cannot be read here", e, ctx)
                arr = ctx.primed
            code = f"{arr}[{self.index_code(self.g.state.base[f.name], f.params, args)}]"
            return f"({code} != 0)" if f.range == "bool" else code
        if f.kind == "nonfluent":
            tab = self.nf_table(f)
            code = f"{tab}[{self.index_code(0, f.params, args)}]"
            return f"({code} != 0)" if f.range == "bool" else code
        if f.kind == "interm":
            name = ctx.interm.get(f.name)
            if name is None:
                raise self.err("intermediate fluent not available here", e, ctx)
            if not f.params:
                return name
            code = f"{name}[{self.index_code(0, f.params, args)}]"
            return f"({code} != 0)" if f.range == "bool" else code
        raise self.err(f"{f.kind} fluent cannot be read here", e, ctx)

    def nf_table(self, f: FluentDef) -> str:
        if f.name not in self.nf_tables:
            self.nf_tables[f.name] = f"NF_{len(self.nf_tables)}"
        return self.nf_tables[f.name]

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
                num = _cast(self.gen(e.args[0], ctx, blk), self.etype(e.args[0]), "real")
                return f"({num} * {rcp})"
        types = [self.etype(a) for a in e.args]
        codes = [self.gen(a, ctx, blk) for a in e.args]
        if op in _CMP:
            t = _join(types[0], types[1])
            if t == "bool" and op in ("==", "!="):
                return f"({codes[0]} {op} {codes[1]})"
            a, b = (_cast(c, ty, _join(t, "int")) for c, ty in zip(codes, types, strict=True))
            return f"({a} {op} {b})"
        if op in _ARITH:
            t = "int"
            for ty in types:
                t = _join(t, ty)
            cs = [_cast(c, ty, t) for c, ty in zip(codes, types, strict=True)]
            if op == "+":
                return "(" + " + ".join(cs) + ")"
            if op == "*":
                return "(" + " * ".join(cs) + ")"
            if op == "-":
                return f"({cs[0]} - {cs[1]})"
            if op == "neg":
                return f"(-{cs[0]})"
            if op in ("min", "max"):
                return f"{op}({cs[0]}, {cs[1]})"
            if op == "abs":
                return f"abs({cs[0]})"
            if op == "pow":
                return f"({cs[0]} ** {cs[1]})"
            if op == "mod":
                return f"({cs[0]} % {cs[1]})"
            return f"({cs[0]} // {cs[1]})"
        fs = [_cast(c, ty, "real") for c, ty in zip(codes, types, strict=True)]
        if op == "/":
            return f"({fs[0]} / {fs[1]})"
        if op == "exp":
            return f"math.exp({fs[0]})"
        if op == "ln":
            return f"math.log({fs[0]})"
        if op == "sqrt":
            return f"math.sqrt({fs[0]})"
        if op == "floor":
            return f"np.int64(math.floor({fs[0]}))"
        if op == "ceil":
            return f"np.int64(math.ceil({fs[0]}))"
        if op == "round":
            return f"np.int64(round({fs[0]}))"
        if op == "sgn":
            x = codes[0]
            return f"(1 if {x} > 0 else (-1 if {x} < 0 else 0))"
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
                blk.emit(f"{t} = {joiner.join(codes) if codes else _lit(op == 'and')}")
            blk.emit(f"if {t}:" if op == "and" else f"if not {t}:")
            blk.splice(sub, 1)
            blk.emit(f"{t} = {c}", 1)
        if t is not None:
            return t
        return "(" + joiner.join(codes) + ")"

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
        if tt == "real":
            text = "np.array([" + ", ".join(_lit(float(v)) for v in vals) + "], dtype=np.float64)"
        else:
            text = _arr([int(v) for v in vals])
        code = f"{self.intern_table('TAB', text)}[{index}]"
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
                vals.append(self.const_value(e, dict(zip(free, combo, strict=True))))
            except (TypeError, ValueError, ZeroDivisionError, OverflowError):
                return None
        return vals, self.index_code(0, types, [ctx.vars[v] for v in free])

    def intern_table(self, stem: str, text: str) -> str:
        """The module constant holding array ``text`` (one per distinct text)."""
        name = next((k for k, t in self.tables.items() if t == text), None) or self.table_name(stem)
        self.tables[name] = text
        return name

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
        text = "np.array([" + ", ".join(_lit(1.0 / v) for v in dens) + "], dtype=np.float64)"
        return f"{self.intern_table('RCP', text)}[{index}]"

    def table_name(self, stem: str) -> str:
        """A fresh module-constant name ``STEM_k`` (numbered per stem)."""
        return f"{stem}_{sum(k.startswith(stem + '_') for k in self.tables)}"

    def const_value(self, e: Expr, b: dict[str, int]) -> Any:
        """The value of a state-free, deterministic expression under variable bindings."""
        if isinstance(e, Const):
            return e.value
        if isinstance(e, Var):
            return b[e.name]
        if isinstance(e, Obj):
            return self.m.types[e.type].index(e.name)
        if isinstance(e, Fluent):
            f = self.m.fluents[e.name]
            key = (e.name, tuple(int(self.const_value(a, b)) for a in e.args))
            return self.m.nonfluent_values.get(key, f.default)
        if isinstance(e, Op):
            return apply_op(e.op, [self.const_value(a, b) for a in e.args])
        if isinstance(e, If):
            return self.const_value(e.then if self.const_value(e.cond, b) else e.else_, b)
        if isinstance(e, Agg):
            vals = [
                self.const_value(
                    e.body, {**b, **dict(zip([v for v, _ in e.vars], combo, strict=True))}
                )
                for combo in self.m.ground_args(tuple(ty for _, ty in e.vars))
            ]
            if e.op == "exists":
                return any(vals)
            if e.op == "forall":
                return all(vals)
            if e.op == "sum":
                return sum(vals)
            if e.op == "prod":
                return math.prod(vals)
            return min(vals) if e.op == "min" else max(vals)
        raise TypeError(type(e).__name__)

    def gen_agg(self, e: Agg, ctx: Ctx, blk: Block) -> str:
        if self.sparse:
            code = self.try_sparse(e, ctx, blk)
            if code is not None:
                return code
        t = self.new()
        bt = self.etype(e.body)
        if e.op == "exists":
            blk.emit(f"{t} = False")
        elif e.op == "forall":
            blk.emit(f"{t} = True")
        elif e.op in ("sum", "prod"):
            rt = "int" if bt == "bool" else bt
            init = (
                ("0" if e.op == "sum" else "1")
                if rt == "int"
                else ("0.0" if e.op == "sum" else "1.0")
            )
            blk.emit(f"{t} = {init}")
        elif e.op in ("min", "max"):
            big = "np.inf" if bt == "real" else "np.int64(9223372036854775807)"
            small = "(-np.inf)" if bt == "real" else "np.int64(-9223372036854775807)"
            blk.emit(f"{t} = {big if e.op == 'min' else small}")
        else:
            raise self.err(f"unknown aggregate '{e.op}'", e, ctx)
        vm, te, ind = self.loops(list(e.vars), blk, 0)
        inner = ctx.child(vm, te)
        body = Block()
        if e.op in ("exists", "forall"):
            c = self.as_bool(e.body, inner, body)
            blk.splice(body, ind)
            if e.op == "exists":
                blk.emit(f"if {c}:", ind)
                blk.emit(f"{t} = True", ind + 1)
            else:
                blk.emit(f"if not {c}:", ind)
                blk.emit(f"{t} = False", ind + 1)
            blk.emit("break", ind + 1)
            for k in range(len(e.vars) - 1, 0, -1):
                blk.emit(f"if {t} == {_lit(e.op == 'exists')}:", k)
                blk.emit("break", k + 1)
            return t
        c = self.gen(e.body, inner, body)
        blk.splice(body, ind)
        rt = "int" if bt == "bool" else bt
        c = _cast(c, bt, rt)
        if e.op == "sum":
            blk.emit(f"{t} += {c}", ind)
        elif e.op == "prod":
            blk.emit(f"{t} *= {c}", ind)
        else:
            blk.emit(f"{t} = {e.op}({t}, {c})", ind)
        return t

    # ---- sparse aggregates -----------------------------------------------------------------
    def is_const(self, x: Expr, bound: set[str]) -> bool:
        """``x`` is deterministic, state- and action-free and reads only ``bound`` variables
        (so its value per binding is known at generation time)."""
        for n in x.walk():
            if isinstance(n, Action) or isinstance(n, Bernoulli | Discrete | Normal | Uniform):
                return False
            if isinstance(n, Fluent) and self.m.fluents[n.name].kind != "nonfluent":
                return False
        return free_vars(x) <= bound

    def sparse_split(self, e: Agg, ok: Any) -> tuple[Expr, Expr, str] | None:
        """``(guard, rest, form)`` with ``guard`` the body's constant part: ``filter`` when
        the body equals the aggregate's identity wherever the guard is false (so only the
        guard's tuples count: ``sum [G ^ B]``, ``exists [G ^ B]``, ``forall [G => B]``,
        ``prod [if G then X else 1]``, ``sum [G * X]``), ``absorb`` when it equals the
        absorbing value there (``forall [G ^ B]``, ``prod [G ^ B]``, ``exists [~G | B]``)."""
        op, body = e.op, e.body
        ident = {"sum": 0, "exists": 0, "prod": 1, "forall": 1}.get(op)
        if ident is None:
            return None

        def part(items: list[Expr]) -> tuple[list[Expr], list[Expr]]:
            return [c for c in items if ok(c)], [c for c in items if not ok(c)]

        if isinstance(body, If) and isinstance(body.else_, Const) and body.else_.value == ident:
            g, r = part(conjuncts(body.cond))
            if g:
                rest = If(and_(*r), body.then, body.else_) if r else body.then
                return and_(*g), rest, "filter"
        if self.etype(body) == "bool":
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
                        if self.etype(body.args[k]) == "bool"
                        else Op("!=", (body.args[k], Const(0)))
                        for k in consts
                    )
                )
                keep = [
                    f for k, f in enumerate(body.args) if k not in consts or self.etype(f) != "bool"
                ]
                rest = Const(1) if not keep else keep[0] if len(keep) == 1 else Op("*", tuple(keep))
                return guard, rest, "filter"
        return None

    def guard_lists(
        self, guard: Expr, outer: list[str], otypes: list[str], avars: list[str], atypes: list[str]
    ) -> tuple[tuple[Any, ...], list[list[tuple[int, ...]]]] | None:
        """Per outer binding (row-major), the aggregate tuples where ``guard`` holds (memo
        key, lists); memoised per guard up to variable names."""
        ren = {v: Var(f"#o{j}") for j, v in enumerate(outer)}
        ren.update({v: Var(f"#a{j}") for j, v in enumerate(avars)})
        key = (subst(guard, ren), tuple(otypes), tuple(atypes))
        if key in self.guard_memo:
            got = self.guard_memo[key]
            return None if got is None else (key, got)
        lists: list[list[tuple[int, ...]]] | None = []
        tuples = list(self.m.ground_args(tuple(atypes)))
        try:
            for row in self.m.ground_args(tuple(otypes)):
                b = dict(zip(outer, row, strict=True))
                hits = []
                for tup in tuples:
                    b.update(zip(avars, tup, strict=True))
                    if self.const_value(guard, b):
                        hits.append(tup)
                lists.append(hits)  # type: ignore[union-attr]
        except (TypeError, ValueError, ZeroDivisionError, OverflowError, KeyError):
            lists = None
        self.guard_memo[key] = lists
        return None if lists is None else (key, lists)

    def csr_tables(
        self, key: tuple[Any, ...], lists: list[list[tuple[int, ...]]]
    ) -> tuple[str, str]:
        """Names of the module constants (offsets, indices) holding ``lists`` as CSR."""
        if key in self.csr_names:
            return self.csr_names[key]
        off = [0]
        flat: list[int] = []
        for hits in lists:
            off.append(off[-1] + len(hits))
            for tup in hits:
                flat.extend(tup)
        nv = len(key[2])  # the aggregate's variables
        texts = (_arr(off), _arr(flat) + (f".reshape({off[-1]}, {nv})" if nv > 1 else ""))
        names = []
        for stem, text in zip(("SPO", "SPI"), texts, strict=True):
            name = next((k for k, v in self.tables.items() if v == text), None) or self.table_name(
                stem
            )
            self.tables[name] = text
            names.append(name)
        self.csr_names[key] = (names[0], names[1])
        return self.csr_names[key]

    def try_sparse(self, e: Agg, ctx: Ctx, blk: Block) -> str | None:
        """``e`` iterated only over the tuples where its body's constant guard holds (CSR
        lists per binding of the guard's outer variables, or unrolled when there are none and
        few tuples); None when the body has no such guard or it is not worth it."""
        avars = [v for v, _ in e.vars]
        atypes = [t for _, t in e.vars]
        bound = set(avars) | {v for v in ctx.vars if v in ctx.tenv}
        split = self.sparse_split(e, lambda c: self.is_const(c, bound))
        if split is None:
            return None
        guard, rest, form = split
        outer = sorted(free_vars(guard) - set(avars))
        otypes = [ctx.tenv[v] for v in outer]
        n_rows = math.prod(self.sizes(tuple(otypes)))
        total = math.prod(self.sizes(tuple(atypes)))
        if n_rows * total > SPARSE_LIMIT or total == 0:
            return None
        got = self.guard_lists(guard, outer, otypes, avars, atypes)
        if got is None:
            return None
        key, lists = got
        if all(len(h) == total for h in lists):
            return None  # the guard always holds: nothing to skip
        op = e.op
        bt = self.etype(e.body)
        rt = "bool" if op in ("exists", "forall") else ("int" if bt == "bool" else bt)
        if op in ("exists", "forall"):
            init, absorbing = _lit(op == "forall"), _lit(op == "exists")
        else:
            init = (
                ("0" if op == "sum" else "1") if rt == "int" else ("0.0" if op == "sum" else "1.0")
            )
            absorbing = "0" if rt == "int" else "0.0"
        tenv = dict(zip(avars, atypes, strict=True))

        def value(x: Expr, c: Ctx, b: Block) -> str:
            if rt == "bool":
                return self.as_bool(x, c, b)
            return _cast(_cast(self.gen(x, c, b), self.etype(x), bt), bt, rt)

        if not outer and (
            len(lists[0]) <= UNROLL_LIMIT or (form == "absorb" and len(lists[0]) < total)
        ):
            hits = lists[0]
            if form == "absorb" and len(hits) < total:
                return absorbing
            items = [
                simplify(
                    subst(rest, {v: Const(i) for v, i in zip(avars, tup, strict=True)}),
                    self.m,
                    ctx.tenv,
                )
                for tup in hits
            ]
            if not items:
                return init
            if op == "exists":
                return self.as_bool(or_(*items), ctx, blk)
            if op == "forall":
                return self.as_bool(and_(*items), ctx, blk)
            codes = [value(x, ctx, blk) for x in items]
            return "(" + (" + " if op == "sum" else " * ").join(codes) + ")"
        if form == "filter" and all(not h for h in lists):
            return init
        if form == "absorb" and all(len(h) < total for h in lists):
            return absorbing
        row = self.index_code(0, tuple(otypes), [ctx.vars[v] for v in outer])
        if form == "filter" and len(avars) == 1 and all(len(h) <= 1 for h in lists):
            # a functional guard (a grid's NORTH, a cell's successor): one index or -1 per row
            text = _arr([h[0][0] if h else -1 for h in lists])
            one = next((k for k, v in self.tables.items() if v == text), None) or self.table_name(
                "SP1"
            )
            self.tables[one] = text
            t, lv = self.new(), self.new("i")
            blk.emit(f"{t} = {init}")
            blk.emit(f"{lv} = {one}[{row}]")
            blk.emit(f"if {lv} >= 0:")
            body = Block()
            c = value(rest, ctx.child({avars[0]: lv}, tenv), body)
            blk.splice(body, 1)
            blk.emit(f"{t} = {c}", 1)
            return t
        bits = self.try_bitmask(op, form, rest, avars, atypes, ctx, lists, row)
        if bits is not None:
            return bits
        off_name, idx_name = self.csr_tables(key, lists)
        t = self.new()
        blk.emit(f"{t} = {init}")
        ind = 0
        if form == "absorb":
            blk.emit(f"if {off_name}[{row} + 1] - {off_name}[{row}] < {total}:")
            blk.emit(f"{t} = {absorbing}", 1)
            blk.emit("else:")
            ind = 1
        k = self.new("k")
        blk.emit(f"for {k} in range({off_name}[{row}], {off_name}[{row} + 1]):", ind)
        vm = {}
        for j, v in enumerate(avars):
            lv = self.new("i")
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
            blk.emit(f"{t} = {_lit(op == 'exists')}", ind + 2)
            blk.emit("break", ind + 2)
        elif op == "sum":
            blk.emit(f"{t} += {c}", ind + 1)
        else:
            blk.emit(f"{t} *= {c}", ind + 1)
        return t

    def try_bitmask(
        self,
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
            self.fast
            and self.in_step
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
        f = self.m.fluents.get(x.name)
        if (
            f is None
            or f.kind != "state"
            or f.range != "bool"
            or f.params != tuple(atypes)
            or len(self.m.types[atypes[0]].objects) > MASK_LIMIT
        ):
            return None
        text = _arr([sum(1 << tup[0] for tup in hits) for hits in lists])
        nm = next((k for k, v in self.tables.items() if v == text), None)
        if nm is None:
            nm = self.table_name("NM")
            self.tables[nm] = text
        if f.name not in self.bitmasks:
            self.bitmasks[f.name] = (
                f"bm{len(self.bitmasks)}",
                self.g.state.base[f.name],
                len(self.m.types[atypes[0]].objects),
            )
        bm = self.bitmasks[f.name][0]
        code = f"({'~' if neg else ''}{bm} & {nm}[{row}])"
        if op == "sum":
            return f"popcount({code})"
        return f"({code} != 0)" if op == "exists" else f"({code} == {nm}[{row}])"

    def gen_discrete(self, e: Discrete, ctx: Ctx, blk: Block) -> str:
        tt = self.etype(e)
        u, t = self.new("u"), self.new()
        probs = [p for _, p in e.outcomes]
        if all(isinstance(p, Const) for p in probs):
            acc, cums = 0.0, []
            for p in probs:
                acc += float(p.value)  # type: ignore[attr-defined]
                cums.append(_lit(acc))
        else:
            cums = []
            prev = None
            for p in probs:
                pc = _cast(self.gen(p, ctx, blk), self.etype(p), "real")
                c = self.new("c")
                blk.emit(f"{c} = {pc}" if prev is None else f"{c} = {prev} + {pc}")
                cums.append(c)
                prev = c
        blk.emit(f"{u} = rand01(rng)")
        vals = []
        for v, _ in e.outcomes:
            sub = Block()
            vals.append((sub, _cast(self.gen(v, ctx, sub), self.etype(v), tt)))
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

    # ---- per-schema pieces -----------------------------------------------------------------
    def spec(self, e: Expr, a: ActionDef | None, tenv: TypeEnv) -> Expr:
        return simplify(specialise(e, a), self.m, tenv)

    def cpf_env(self, f: FluentDef, base: TypeEnv) -> dict[str, str]:
        assert f.cpf is not None
        return {**base, **dict(zip(f.cpf.vars, f.params, strict=True))}

    def interm_order(self) -> list[FluentDef]:
        ims = self.m.fluents_of("interm")
        return sorted(ims, key=lambda f: (f.level, ims.index(f)))

    def gen_schema(self, a: ActionDef, blk: Block, ind: int) -> None:
        """The body of one schema's branch in ``step``."""
        penv = schema_env(a)
        vars_ = {param_var(k): f"p{k}" for k in range(len(a.params))}
        for k in range(len(a.params)):
            blk.emit(f"p{k} = ACT_ARGS[a, {k}]", ind)
        # specialise every piece first, then compute only the live intermediates
        nxt: list[tuple[FluentDef, Expr]] = []
        for f in self.m.fluents_of("state"):
            if f.cpf is None:
                continue
            e = self.spec(f.cpf.expr, a, self.cpf_env(f, penv))
            if not _is_frame(f, e):
                nxt.append((f, e))
        coding = obs_coding(self.m, a)
        obs: list[tuple[FluentDef, Expr | None]] = []
        for name in coding.fluents:
            f = self.m.fluents[name]
            obs.append(
                (f, None if f.cpf is None else self.spec(f.cpf.expr, a, self.cpf_env(f, penv)))
            )
        reward = self.spec(self.m.reward, a, penv)
        ims = {
            f.name: (f, self.spec(f.cpf.expr, a, self.cpf_env(f, penv)))
            for f in self.interm_order()
            if f.cpf is not None
        }
        live = _live_interms(
            [e for _, e in nxt] + [e for _, e in obs if e is not None] + [reward], ims
        )
        interm_names: dict[str, str] = {}
        base_ctx = Ctx(vars_, dict(penv), interm=interm_names)
        for f in _topo(self.interm_order(), ims, live):
            if f.cpf is None:
                raise ModelError(f"intermediate fluent '{f.name}' has no CPF", f.src)
            e = ims[f.name][1]
            ctx = base_ctx.child({}, {})
            ctx.primed = None
            ctx.where = f"intermediate fluent '{f.name}' under action '{a.name}'"
            tt = self.frange_type(f)
            if not f.params:
                b = Block()
                code = _cast(self.gen(e, ctx, b), self.etype(e), tt)
                blk.splice(b, ind)
                name = f"b{self.schema_index[a.name]}_{_ident(f.name)}"
                blk.emit(f"{name} = {code}", ind)
            elif not is_stochastic(e) and not any(
                isinstance(x, Fluent) and x.primed for x in e.walk()
            ):
                # deterministic: expand at each read instead of filling an array (no
                # allocation, so the step can run without reference counting)
                base_ctx.macros[f.name] = (f.cpf.vars, e)
                continue
            else:
                name = f"b{self.schema_index[a.name]}_I{len(interm_names)}"
                n = math.prod(self.sizes(f.params))
                dt = "np.float64" if tt == "real" else "np.int64"
                blk.emit(f"{name} = np.empty({n}, dtype={dt})", ind)
                self.allocates = True
                vm, te, i2 = self.loops(list(zip(f.cpf.vars, f.params, strict=True)), blk, ind)
                b = Block()
                code = self.gen(e, ctx.child(vm, te), b)
                blk.splice(b, i2)
                idx = self.index_code(0, f.params, [vm[v] for v in f.cpf.vars])
                blk.emit(
                    f"{name}[{idx}] = {_cast(code, self.etype(e), 'real' if tt == 'real' else 'int')}",
                    i2,
                )
            interm_names[f.name] = name
        for f, e in nxt:
            ctx = base_ctx.child({}, {})
            ctx.primed = None
            ctx.where = f"next-state CPF of '{f.name}' under action '{a.name}'"
            self.gen_writes(f, e, ctx, blk, ind)
        self.gen_obs(coding, obs, base_ctx, blk, ind, a)
        ctx = base_ctx.child({}, {})
        ctx.where = f"reward under action '{a.name}'"
        b = Block()
        code = _cast(self.gen(reward, ctx, b), self.etype(reward), "real")
        blk.splice(b, ind)
        blk.emit(f"r = {code}", ind)

    def gen_writes(self, f: FluentDef, e: Expr, ctx: Ctx, blk: Block, ind: int) -> None:
        """Writes of one state fluent's specialised CPF: indexed where a case binds the
        instance, looped where it does not; cases are emitted last-first so the first case
        that holds wins (every case reads only ``s``)."""
        assert f.cpf is not None
        cvars = list(f.cpf.vars)
        ctypes = dict(zip(cvars, f.params, strict=True))
        frame = _frame(f)
        chain: list[tuple[Expr, Expr]] = []
        x = e
        while isinstance(x, If):
            chain.append((x.cond, x.then))
            x = x.else_
        if x == frame:
            cases, default = chain, None
        else:
            k = 0
            while k < len(chain) and self._bindings(chain[k][0], cvars, ctypes, ctx)[0]:
                k += 1
            cases = chain[:k]
            default = x
            for c, v in reversed(chain[k:]):
                default = If(c, v, default)
        if default is not None:
            self.emit_case(f, TRUE, default, ctx, blk, ind)
        for c, v in reversed(cases):
            self.emit_case(f, c, v, ctx, blk, ind)

    def _bindings(
        self, cond: Expr, cvars: list[str], ctypes: dict[str, str], ctx: Ctx
    ) -> tuple[dict[str, Expr], list[Expr]]:
        bound: dict[str, Expr] = {}
        rest: list[Expr] = []
        for c in conjuncts(cond):
            for v in cvars:
                if v in bound:
                    continue
                b = binding_of(c, v)
                if b is not None and not (free_vars(b) & set(cvars)) and not is_stochastic(b):
                    bound[v] = b
                    g = _in_range_guard(b, ctypes[v], self.m, ctx.tenv)
                    if g != TRUE:
                        rest.append(g)
                    break
            else:
                rest.append(c)
        return bound, rest

    def emit_case(
        self, f: FluentDef, cond: Expr, val: Expr, ctx: Ctx, blk: Block, ind: int
    ) -> None:
        assert f.cpf is not None
        cvars = list(f.cpf.vars)
        ctypes = dict(zip(cvars, f.params, strict=True))
        bound, rest = self._bindings(cond, cvars, ctypes, ctx)
        rest = [subst(c, bound) for c in rest]
        val = subst(val, bound)
        unbound = [v for v in cvars if v not in bound]
        outer = [c for c in rest if not (free_vars(c) & set(unbound))]
        inner = [c for c in rest if free_vars(c) & set(unbound)]
        if and_(*outer) == FALSE or and_(*inner) == FALSE:
            return
        p = _bernoulli_p(val) if f.range == "bool" else None
        if p is not None and not outer and not inner and not bound and unbound:
            self.emit_bernoulli_loop(f, p, ctx, blk, ind)
            return
        if outer:
            c = self.as_bool(and_(*outer), ctx, blk_ := Block())
            blk.splice(blk_, ind)
            blk.emit(f"if {c}:", ind)
            ind += 1
        vm, te, ind = self.loops([(v, ctypes[v]) for v in unbound], blk, ind)
        ictx = ctx.child(vm, te)
        if inner:
            b = Block()
            c = self.as_bool(and_(*inner), ictx, b)
            blk.splice(b, ind)
            blk.emit(f"if {c}:", ind)
            ind += 1
        b = Block()
        code = _cast(self.gen(val, ictx, b), self.etype(val), "int")
        blk.splice(b, ind)
        args = []
        for v in cvars:
            if v in bound:
                args.append(
                    _cast(self.gen(bound[v], ictx, b2 := Block()), self.etype(bound[v]), "int")
                )
                blk.splice(b2, ind)
            else:
                args.append(vm[v])
        idx = self.index_code(self.g.state.base[f.name], f.params, args)
        blk.emit(f"out[{idx}] = {code}", ind)

    def emit_bernoulli_loop(self, f: FluentDef, p: Expr, ctx: Ctx, blk: Block, ind: int) -> None:
        """Every instance of bool fluent ``f`` ~ Bernoulli(``p``) (deterministic ``p``), with
        32-bit draws ``u32_at(x, j, n // 2)``: in place (plain form), or (fast) in two passes,
        thresholds into ``out`` then one branch-free pass over the fluent's contiguous slots
        taking the pair of draws ``(k, k + n // 2)`` from output ``k``: the same numbers."""
        assert f.cpf is not None
        cvars = list(f.cpf.vars)
        n = math.prod(self.sizes(f.params))
        m = n // 2
        base = self.g.state.base[f.name]
        x = self.new("x")
        blk.emit(f"{x} = rng[0]", ind)
        vm, te, i2 = self.loops(list(zip(cvars, f.params, strict=True)), blk, ind)
        b = Block()
        pc = _cast(self.gen(p, ctx.child(vm, te), b), self.etype(p), "real")
        blk.splice(b, i2)
        flat = self.index_code(0, f.params, [vm[v] for v in cvars])
        idx = self.index_code(base, f.params, [vm[v] for v in cvars])
        if not self.fast:
            blk.emit(
                f"out[{idx}] = np.int64(u32_at({x}, {flat}, {m}) < bern_threshold32({pc}))", i2
            )
        else:
            blk.emit(f"out[{idx}] = bern_threshold32({pc})", i2)
            k, z = self.new("k"), self.new("z")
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

    def gen_obs_bernoulli(self, f: FluentDef, p: Expr, ctx: Ctx, blk: Block, ind: int) -> None:
        """``oid`` digits of a one-parameter bool observation fluent ~ Bernoulli(``p``) with
        32-bit draws ``u32_at(x, j, n // 2)`` (as ``emit_bernoulli_loop``): in place (plain), or
        (fast) instances ``k`` and ``k + n // 2`` from output ``k`` in one loop, digits added
        at their place values (no loop-carried chain)."""
        assert f.cpf is not None
        v, ty = f.cpf.vars[0], f.params[0]
        n = math.prod(self.sizes(f.params))
        m = n // 2
        x = self.new("x")
        blk.emit(f"{x} = rng[0]", ind)

        def prob(at: str, sub: Block) -> str:
            code = self.gen(p, ctx.child({v: at}, {v: ty}), sub)
            return f"bern_threshold32({_cast(code, self.etype(p), 'real')})"

        if not self.fast:
            vm, te, i2 = self.loops([(v, ty)], blk, ind)
            b = Block()
            t = prob(vm[v], b)
            blk.splice(b, i2)
            blk.emit(f"oid = oid * 2 + np.int64(u32_at({x}, {vm[v]}, {m}) < {t})", i2)
        else:
            text = _arr([2 ** (n - 1 - q) for q in range(n)])
            pw = next((k for k, t in self.tables.items() if t == text), None)
            if pw is None:
                pw = self.table_name("PW")
                self.tables[pw] = text
            blk.emit(f"oid = oid * {2**n}", ind)
            if m:
                k, z = self.new("k"), self.new("z")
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
        self,
        coding: ObsCoding,
        obs: list[tuple[FluentDef, Expr | None]],
        base: Ctx,
        blk: Block,
        ind: int,
        a: ActionDef,
    ) -> None:
        """``oid`` = mixed radix (or hash) over the observed ground fluents in layout order."""
        if coding.hashed:  # unsigned arithmetic: signed overflow is undefined for LLVM
            blk.emit(f"hsh = np.uint64({_FNV_OFFSET})", ind)
        k = 0
        for f, e in obs:
            if e is None or f.cpf is None:
                raise ModelError(f"observation fluent '{f.name}' has no CPF", f.src)
            radix, low = coding.radix[k], coding.low[k]
            k += math.prod(self.sizes(f.params))
            ctx = base.child({}, {})
            ctx.where = f"observation CPF of '{f.name}' under action '{a.name}'"
            bp = _bernoulli_p(e) if f.range == "bool" else None
            if (
                bp is not None
                and len(f.params) == 1
                and not coding.hashed
                and radix == 2
                and low == 0
            ):
                self.gen_obs_bernoulli(f, bp, ctx, blk, ind)
                continue
            vm, te, i2 = self.loops(list(zip(f.cpf.vars, f.params, strict=True)), blk, ind)
            ctx = ctx.child(vm, te)
            b = Block()
            code = _cast(self.gen(e, ctx, b), self.etype(e), "int")
            blk.splice(b, i2)
            if coding.hashed:
                blk.emit(f"hsh = _mix(hsh, {code})", i2)
            else:
                d = code if low == 0 else f"({code} - {low})"
                blk.emit(f"oid = oid * {radix} + {d}", i2)
        if coding.hashed:
            blk.emit("oid = np.int64(hsh >> np.uint64(1))", ind)

    # ---- legality --------------------------------------------------------------------------
    def literal_tables(self) -> tuple[list[int], list[int], list[int], list[int]]:
        """Per ground action: its precondition as (index, value) literals, or -1 (fallback)."""
        start: list[int] = []
        count: list[int] = []
        idx: list[int] = []
        val: list[int] = []
        for ga in self.g.actions:
            a = self.m.actions[ga.schema]
            b = {v: i for (v, _), i in zip(a.params, ga.args, strict=True)}
            pre = partial_eval(a.precondition, self.m, b, action=(ga.schema, ga.args))
            lits = self._literals(pre)
            start.append(len(idx))
            if lits is None:
                count.append(-1)
                continue
            count.append(len(lits))
            for i, v in lits:
                idx.append(i)
                val.append(v)
        return start, count, idx, val

    def _literals(self, e: Expr) -> list[tuple[int, int]] | None:
        out = []
        for c in conjuncts(e):
            lit = self._literal(c)
            if lit is None:
                return None
            out.append(lit)
        return out

    def _literal(self, c: Expr) -> tuple[int, int] | None:
        neg = False
        if isinstance(c, Op) and c.op == "not":
            c, neg = c.args[0], True
        if isinstance(c, Fluent):
            key = self._state_key(c)
            if key is None or self.m.fluents[c.name].range != "bool":
                return None
            return (self.g.state.index[key], 0 if neg else 1)
        if not neg and isinstance(c, Op) and c.op == "==":
            a, b = c.args
            if isinstance(a, Const):
                a, b = b, a
            if isinstance(a, Fluent) and isinstance(b, Const) and not isinstance(b.value, float):
                key = self._state_key(a)
                if key is not None:
                    return (self.g.state.index[key], int(b.value))
        return None

    def _state_key(self, c: Fluent) -> GroundKey | None:
        f = self.m.fluents.get(c.name)
        if f is None or f.kind != "state" or c.primed:
            return None
        if not all(isinstance(x, Const) for x in c.args):
            return None
        return (c.name, tuple(int(x.value) for x in c.args))  # type: ignore[attr-defined]

    # ---- module text -----------------------------------------------------------------------
    def module(self) -> str:
        m, g = self.m, self.g
        n = g.state.size
        acts = g.actions
        if not acts:
            raise ModelError(f"model '{m.name}' has no ground action left after pruning", m.src)
        n_args = max([len(a.params) for a in self.schemas] + [1])
        act_schema = [self.schema_index[ga.schema] for ga in acts]
        act_args = []
        for ga in acts:
            act_args.extend(list(ga.args) + [0] * (n_args - len(ga.args)))
        pstart, pcount, pidx, pval = self.literal_tables()
        slow = sorted({act_schema[i] for i, c in enumerate(pcount) if c < 0})

        # legal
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
                a = self.schemas[si]
                lg.emit(f"{'if' if j == 0 else 'elif'} sch == {si}:")
                for k in range(len(a.params)):
                    lg.emit(f"p{k} = ACT_ARGS[a, {k}]", 1)
                pmap = {v: Var(param_var(k)) for k, (v, _) in enumerate(a.params)}
                pre = self.spec(subst(a.precondition, pmap), a, schema_env(a))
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
                code = self.as_bool(pre, ctx, b)
                lg.splice(b, 1)
                lg.emit(f"return {code}", 1)
        lg.emit("return False")

        # step
        st = Block()
        st.emit(f"for i in range({n}):")
        st.emit("out[i] = s[i]", 1)
        st.emit("if not _legal(s, a):")
        st.emit(f"return np.int64(-1), {_lit(float(m.invalid_penalty))}, False", 1)
        st.emit("sch = ACT_SCHEMA[a]")
        st.emit("oid = np.int64(0)")
        st.emit("r = 0.0")
        branches: list[tuple[int, Block]] = []
        self.in_step = True
        for si, a in enumerate(self.schemas):
            if si not in act_schema:
                continue
            b = Block()
            self.gen_schema(a, b, 0)
            if not b.lines:
                b.emit("pass")
            branches.append((si, b))
        self.in_step = False
        for bm, base, cnt in self.bitmasks.values():  # bit j = instance j is true in ``s``
            st.emit(f"{bm} = np.int64(0)")
            st.emit(f"for jm in range({cnt}):")
            st.emit(f"{bm} |= np.int64(s[{f'{base} + jm' if base else 'jm'}] != 0) << jm", 1)
        for si, b in branches:
            st.emit(f"{'if' if si == min(act_schema) else 'elif'} sch == {si}:")
            st.splice(b, 1)
        st.emit("done = False")
        after = Ctx({}, {}, cur="out", primed="out", where="goal")
        if m.goal is not None:
            ge = self.spec(m.goal.condition, None, {})
            b = Block()
            c = self.as_bool(ge, after, b)
            st.splice(b, 0)
            st.emit(f"if {c}:")
            st.emit(f"r += {_lit(float(m.goal.reward))}", 1)
            st.emit("done = True", 1)
        if m.terminal is not None:
            after.where = "terminal condition"
            te = self.spec(m.terminal, None, {})
            b = Block()
            c = self.as_bool(te, after, b)
            st.splice(b, 0)
            st.emit(f"if {c}:")
            st.emit("done = True", 1)
        st.emit("return oid, r, done")

        init_tables = self.init_tables()

        head = [
            f"# Generated by rospomdp.compile (generator {GENERATOR_VERSION}, "
            f"{generator_hash()}) for model {m.name!r} ({m.content_hash}). Do not edit.",
            "import math",
            "import numpy as np",
            "from numba import njit",
            "from rospomdp.compile.api import INIT_SIG, LEGAL_SIG, STEP_SIG",
            "from rospomdp.compile.bits import popcount, select",
            "from rospomdp.compile.rng import bern_threshold32, hi32, lo32, out_at, rand01, skip,"
            " u32_at",
            f"GENERATOR = {generator_hash()!r}",
            f"MODEL_HASH = {m.content_hash!r}",
            f"N_STATE = {n}",
            f"N_ACTIONS = {len(acts)}",
            f"ACT_SCHEMA = {_arr(act_schema)}",
            f"ACT_ARGS = {_arr(act_args)}.reshape({len(acts)}, {n_args})",
            f"PRE_START = {_arr(pstart)}",
            f"PRE_N = {_arr(pcount)}",
            f"PRE_IDX = {_arr(pidx)}",
            f"PRE_VAL = {_arr(pval)}",
        ]
        for name, tab in init_tables.items():
            head.append(f"{name} = {tab}")
        for fname, tab in self.nf_tables.items():
            head.append(f"{tab} = {self.nf_array(m.fluents[fname])}  # {fname}")
        for tab, text in self.tables.items():
            head.append(f"{tab} = {text}")
        parts = [
            "\n".join(head),
            "",
            _HELPERS,
            "@njit(cache=True)\ndef _legal(s, a):\n" + lg.text(1),
            "@njit(LEGAL_SIG, cache=True)\ndef legal(s, a):\n    return _legal(s, a)\n",
            f"@njit(STEP_SIG{_FASTMATH if self.fast else ''}, cache=True)\n"
            "def step(s, a, out, rng):\n" + st.text(1),
            "@njit(INIT_SIG, cache=True)\ndef init(out, rng):\n" + _INIT_BODY,
        ]
        text = "\n\n".join(parts)
        if not self.allocates:
            text = text.replace("cache=True)", "cache=True, _nrt=False)")
        return text

    def nf_array(self, f: FluentDef) -> str:
        vals = []
        for args in self.m.ground_args(f.params):
            v = self.m.nonfluent_values.get((f.name, tuple(args)), f.default)
            if isinstance(v, str):
                v = self.m.types[f.range].index(v)
            vals.append(v)
        if f.range == "real":
            return "np.array([" + ", ".join(_lit(float(v)) for v in vals) + "], dtype=np.float64)"
        return _arr([int(v) for v in vals])

    def init_tables(self) -> dict[str, str]:
        m, g = self.m, self.g
        default = []
        for k in g.state.keys:
            f = m.fluents[k[0]]
            default.append(self.value_int(f, f.default, f.src))
        facts = [self.assign(a) for a in m.initial.facts]
        ch_start, opt_asg = [0], [0]
        opt_cum: list[float] = []
        asg: list[tuple[int, int]] = []
        for c in m.initial.choices:
            acc = 0.0
            for o in c.options:
                acc += float(o.weight)
                opt_cum.append(acc)
                asg.extend(self.assign(x) for x in o.assignments)
                opt_asg.append(len(asg))
            ch_start.append(len(opt_cum))
        ber = [(self.key_index(b.fluent, b.args, b.src), float(b.p)) for b in m.initial.bernoulli]
        return {
            "INIT_DEFAULT": _arr(default),
            "FACT_IDX": _arr([i for i, _ in facts]),
            "FACT_VAL": _arr([v for _, v in facts]),
            "N_CHOICES": str(len(m.initial.choices)),
            "CH_START": _arr(ch_start),
            "OPT_CUM": "np.array([" + ", ".join(_lit(x) for x in opt_cum) + "], dtype=np.float64)",
            "OPT_ASG": _arr(opt_asg),
            "ASG_IDX": _arr([i for i, _ in asg]),
            "ASG_VAL": _arr([v for _, v in asg]),
            "BER_IDX": _arr([i for i, _ in ber]),
            "BER_P": "np.array([" + ", ".join(_lit(p) for _, p in ber) + "], dtype=np.float64)",
        }

    def key_index(self, fluent: str, args: tuple[str, ...], src: Any) -> int:
        f = self.m.fluents.get(fluent)
        if f is None or f.kind != "state":
            raise ModelError(
                f"initial belief assigns '{fluent}', which is not a state fluent",
                src,
                did_you_mean(fluent, [x.name for x in self.m.fluents_of("state")]),
            )
        try:
            idx = tuple(self.m.types[t].index(o) for t, o in zip(f.params, args, strict=True))
        except (ValueError, KeyError) as ex:
            raise ModelError(f"initial belief: bad arguments {args} for '{fluent}'", src) from ex
        return self.g.state.index[(fluent, idx)]

    def value_int(self, f: FluentDef, v: Any, src: Any) -> int:
        if isinstance(v, str):
            if f.range not in self.m.types:
                raise ModelError(f"value '{v}' for '{f.name}' of range {f.range}", src)
            return self.m.types[f.range].index(v.lstrip("@"))
        return int(v)

    def assign(self, a: Assignment) -> tuple[int, int]:
        i = self.key_index(a.fluent, a.args, a.src)
        return i, self.value_int(self.m.fluents[a.fluent], a.value, a.src)


def _frame(f: FluentDef) -> Fluent:
    assert f.cpf is not None
    return Fluent(f.name, tuple(Var(v) for v in f.cpf.vars))


#: longest pair of ``if`` arms (code characters) computed both, branch-free, by ``select``
SELECT_LIMIT = 240
_SAFE_OPS = frozenset(
    {
        "+",
        "-",
        "*",
        "/",
        "neg",
        "not",
        "and",
        "or",
        "=>",
        "<=>",
        "min",
        "max",
        "abs",
        "==",
        "!=",
        "<",
        "<=",
        ">",
        ">=",
    }
)


def _speculable(e: Expr, code: str) -> bool:
    """Whether an ``if`` arm may be computed even where its condition is false: no draws, no
    operation that can fail or fault (division, modulo, powers, logs, roots; fluent reads at
    computed indices), and short (``SELECT_LIMIT``)."""
    if len(code) > SELECT_LIMIT // 2 or is_stochastic(e):
        return False
    for x in e.walk():
        if isinstance(x, Op) and x.op not in _SAFE_OPS:
            return False
        if isinstance(x, Fluent | Action) and not all(isinstance(a, Var | Obj) for a in x.args):
            return False
        if isinstance(x, Discrete | Normal | Uniform | Bernoulli):
            return False
    return not any(tok in code for tok in (" / ", " // ", " % ", " ** ", "math."))


def _bernoulli_p(e: Expr) -> Expr | None:
    """``p`` if ``e`` is one Bernoulli draw whatever happens: a Bernoulli, or an ``if`` tree
    with deterministic conditions and Bernoulli leaves of deterministic ``p`` (then ``p`` is
    the same tree over the leaves' probabilities); else None."""
    if isinstance(e, Bernoulli):
        return None if is_stochastic(e.p) else e.p
    if isinstance(e, If) and not is_stochastic(e.cond):
        a, b = _bernoulli_p(e.then), _bernoulli_p(e.else_)
        if a is not None and b is not None:
            return If(e.cond, a, b, e.src)
    return None


def _is_frame(f: FluentDef, e: Expr) -> bool:
    return e == _frame(f)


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


def _ident(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)


def _arr(vals: list[int]) -> str:
    return "np.array([" + ", ".join(str(int(v)) for v in vals) + "], dtype=np.int64)"


_HELPERS = f"""@njit(cache=True)
def _randn(rng):
    u1 = 1.0 - rand01(rng)
    u2 = rand01(rng)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(6.283185307179586 * u2)


@njit(cache=True)
def _mix(h, v):
    return (h ^ np.uint64(v)) * np.uint64({_FNV_PRIME})
"""

_INIT_BODY = """    for i in range(N_STATE):
        out[i] = INIT_DEFAULT[i]
    for k in range(FACT_IDX.shape[0]):
        out[FACT_IDX[k]] = FACT_VAL[k]
    for c in range(N_CHOICES):
        u = rand01(rng)
        o1 = CH_START[c + 1]
        chosen = o1 - 1
        for o in range(CH_START[c], o1):
            if u < OPT_CUM[o]:
                chosen = o
                break
        for k in range(OPT_ASG[chosen], OPT_ASG[chosen + 1]):
            out[ASG_IDX[k]] = ASG_VAL[k]
    for k in range(BER_IDX.shape[0]):
        out[BER_IDX[k]] = 1 if rand01(rng) < BER_P[k] else 0
"""


def generate(model: Model, sparse: bool = True, fast: bool = True) -> str:
    """The generated module's source text (deterministic for a given model). ``sparse=False``
    loops constant-guarded aggregates over every tuple, ``fast=False`` draws every sample in
    place with ``rand01`` (the references for tests)."""
    return Codegen(model, sparse, fast).module()
