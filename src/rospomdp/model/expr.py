"""The expression IR: a small typed tree for preconditions, CPFs, observations and reward.

Both front-ends lower into these nodes, so every later layer (interpreter, compiler, RDDL writer)
handles one language. Nodes are frozen dataclasses; ``src`` (where the construct was read) is
kept for error messages and never takes part in equality or hashing.

Values: booleans are ``bool``, integers ``int``, reals ``float``; an object or enum value is the
object's index within its type (``Obj`` evaluates to that index).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

from rospomdp.errors import SourceRef

#: Operators of ``Op`` and how many arguments they take (None = two or more).
OPS: dict[str, int | None] = {
    "and": None,
    "or": None,
    "not": 1,
    "=>": 2,
    "<=>": 2,
    "==": 2,
    "!=": 2,
    "<": 2,
    "<=": 2,
    ">": 2,
    ">=": 2,
    "+": None,
    "-": 2,
    "*": None,
    "/": 2,
    "neg": 1,
    "min": 2,
    "max": 2,
    "abs": 1,
    "sgn": 1,
    "floor": 1,
    "ceil": 1,
    "round": 1,
    "exp": 1,
    "ln": 1,
    "sqrt": 1,
    "pow": 2,
    "mod": 2,
    "div": 2,
}
AGGREGATES = ("exists", "forall", "sum", "prod", "min", "max")


@dataclass(frozen=True)
class Expr:
    """Base of every IR node."""

    def children(self) -> tuple[Expr, ...]:
        return ()

    def walk(self) -> Iterator[Expr]:
        """This node and all below it, depth first."""
        yield self
        for c in self.children():
            yield from c.walk()


@dataclass(frozen=True)
class Const(Expr):
    value: bool | int | float
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Var(Expr):
    """A bound variable such as ``?robot``; evaluates to an object index."""

    name: str
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Obj(Expr):
    """A named object or enum value (``$can``, ``@high``) of a type."""

    type: str
    name: str
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Fluent(Expr):
    """A fluent's value: ``name(args)``; ``primed`` reads the next state (RDDL ``name'``)."""

    name: str
    args: tuple[Expr, ...] = ()
    primed: bool = False
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return self.args


@dataclass(frozen=True)
class Action(Expr):
    """True iff the executed ground action is ``name(args)`` (an RDDL action fluent)."""

    name: str
    args: tuple[Expr, ...] = ()
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return self.args


@dataclass(frozen=True)
class Op(Expr):
    op: str
    args: tuple[Expr, ...]
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return self.args


@dataclass(frozen=True)
class If(Expr):
    cond: Expr
    then: Expr
    else_: Expr
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return (self.cond, self.then, self.else_)


@dataclass(frozen=True)
class Agg(Expr):
    """A quantifier or aggregate over typed variables: exists, forall, sum, prod, min, max."""

    op: str
    vars: tuple[tuple[str, str], ...]  # (variable name, type name)
    body: Expr
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return (self.body,)


@dataclass(frozen=True)
class Bernoulli(Expr):
    p: Expr
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return (self.p,)


@dataclass(frozen=True)
class Discrete(Expr):
    """A categorical choice: ``outcomes`` are (value, probability) pairs."""

    outcomes: tuple[tuple[Expr, Expr], ...]
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return tuple(e for pair in self.outcomes for e in pair)


@dataclass(frozen=True)
class Normal(Expr):
    mean: Expr
    var: Expr
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return (self.mean, self.var)


@dataclass(frozen=True)
class Uniform(Expr):
    low: Expr
    high: Expr
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def children(self) -> tuple[Expr, ...]:
        return (self.low, self.high)


DISTRIBUTIONS = (Bernoulli, Discrete, Normal, Uniform)

TRUE = Const(True)
FALSE = Const(False)


def and_(*args: Expr) -> Expr:
    """Conjunction that drops ``true`` and collapses trivial cases."""
    items = [a for a in args if a != TRUE]
    if any(a == FALSE for a in items):
        return FALSE
    if not items:
        return TRUE
    return items[0] if len(items) == 1 else Op("and", tuple(items))


def or_(*args: Expr) -> Expr:
    """Disjunction that drops ``false`` and collapses trivial cases."""
    items = [a for a in args if a != FALSE]
    if any(a == TRUE for a in items):
        return TRUE
    if not items:
        return FALSE
    return items[0] if len(items) == 1 else Op("or", tuple(items))


def not_(a: Expr) -> Expr:
    if a == TRUE:
        return FALSE
    if a == FALSE:
        return TRUE
    return Op("not", (a,))


def is_stochastic(e: Expr) -> bool:
    """Whether evaluating ``e`` draws random numbers."""
    return any(isinstance(n, DISTRIBUTIONS) for n in e.walk())


def to_text(e: Expr) -> str:
    """The expression as RDDL-like source text (for error messages and summaries)."""
    if isinstance(e, Const):
        return ("true" if e.value else "false") if isinstance(e.value, bool) else repr(e.value)
    if isinstance(e, Var):
        return e.name if e.name.startswith("?") else "?" + e.name
    if isinstance(e, Obj):
        return e.name if e.name.startswith("@") else "@" + e.name
    if isinstance(e, Fluent | Action):
        name = e.name + ("'" if isinstance(e, Fluent) and e.primed else "")
        return f"{name}({', '.join(to_text(a) for a in e.args)})" if e.args else name
    if isinstance(e, Op):
        if e.op == "not":
            return f"~{to_text(e.args[0])}"
        if e.op == "neg":
            return f"-{to_text(e.args[0])}"
        if OPS[e.op] == 1 or e.op in ("min", "max", "pow", "mod", "div"):
            return f"{e.op}[{', '.join(to_text(a) for a in e.args)}]"
        sym = {"and": "^", "or": "|"}.get(e.op, e.op)
        return "(" + f" {sym} ".join(to_text(a) for a in e.args) + ")"
    if isinstance(e, If):
        return f"if ({to_text(e.cond)}) then {to_text(e.then)} else {to_text(e.else_)}"
    if isinstance(e, Agg):
        vs = ", ".join(f"{v if v.startswith('?') else '?' + v} : {t}" for v, t in e.vars)
        return f"{e.op}_{{{vs}}} [{to_text(e.body)}]"
    if isinstance(e, Bernoulli):
        return f"Bernoulli({to_text(e.p)})"
    if isinstance(e, Discrete):
        return "Discrete(" + ", ".join(f"{to_text(v)} : {to_text(p)}" for v, p in e.outcomes) + ")"
    if isinstance(e, Normal):
        return f"Normal({to_text(e.mean)}, {to_text(e.var)})"
    if isinstance(e, Uniform):
        return f"Uniform({to_text(e.low)}, {to_text(e.high)})"
    return repr(e)
