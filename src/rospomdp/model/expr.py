"""The expression IR: a small typed tree for preconditions, CPFs, observations and reward.

Both front-ends lower into these nodes, so every later layer (interpreter, compiler, RDDL writer)
handles one language. Nodes are frozen dataclasses; ``src`` (where the construct was read) is
kept for error messages and never takes part in equality or hashing.

Values: booleans are ``bool``, integers ``int``, reals ``float``; an object or enum value is the
object's index within its type (``Obj`` evaluates to that index).

One way to walk the node types: a walker (the interpreter, the folder, the model checker, the
RDDL writer, the compiler's typing, emission and constant evaluation, ``to_text``,
``rewrite.rebuild``) is a table from node class to one handler, built by ``by_node``, and looks
its handler up by ``type(e)``. ``by_node`` refuses a table that misses a class of ``NODES`` (or
holds a class that is not a node) when the walker's module is imported, naming the walker and
the class; ``tests/model/test_walkers.py`` checks that ``NODES`` is every node class. So adding
a node type is: the class here, its name in ``NODES``, one handler in each walker, and each
walker that lacks one fails loudly. Why a table: an ``isinstance`` ladder or a ``match`` falls
through to a default when a case is missing, ``functools.singledispatch`` falls back to the
``Expr`` handler and checks nothing, and a visitor class with ``accept`` methods puts double
dispatch in every node and fits badly the walkers that carry arguments of their own (an
environment, a code block); a table is checked whole, read in one place, and its lookup is as
fast as the first arm of a ladder. A walker that switches on operator names uses an operator
table the same way (``simplify.OP_VALUE``, the writer's ``INFIX``). Transforms that replace a
few node types and rebuild the rest use ``rewrite.transform``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TypeVar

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
#: Every node class: each walker's table (``by_node``) has one handler for each.
NODES: tuple[type[Expr], ...] = (
    Const,
    Var,
    Obj,
    Fluent,
    Action,
    Op,
    If,
    Agg,
    Bernoulli,
    Discrete,
    Normal,
    Uniform,
)
#: walker name -> its handler table (every table ``by_node`` built; read by the tests)
WALKERS: dict[str, Mapping[type[Expr], object]] = {}

H = TypeVar("H")


def by_node(walker: str, handlers: Mapping[type[Expr], H]) -> dict[type[Expr], H]:
    """A walker's table: ``handlers`` checked to hold one entry for each class of ``NODES``
    and nothing else (TypeError naming the walker and the classes otherwise)."""
    missing = [t.__name__ for t in NODES if t not in handlers]
    extra = [t.__name__ for t in handlers if t not in NODES]
    faults = [f"no handler for {', '.join(missing)}"] if missing else []
    faults += [f"handlers for classes that are not nodes: {', '.join(extra)}"] if extra else []
    if faults:
        raise TypeError(f"expression walker {walker!r}: {'; '.join(faults)}")
    table = dict(handlers)
    WALKERS[walker] = table
    return table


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
    return _TEXT[type(e)](e)


def _var_text(name: str) -> str:
    return name if name.startswith("?") else "?" + name


def _call_text(e: Fluent | Action) -> str:
    name = e.name + ("'" if isinstance(e, Fluent) and e.primed else "")
    return f"{name}({', '.join(to_text(a) for a in e.args)})" if e.args else name


def _op_text(e: Op) -> str:
    if e.op == "not":
        return f"~{to_text(e.args[0])}"
    if e.op == "neg":
        return f"-{to_text(e.args[0])}"
    if OPS[e.op] == 1 or e.op in ("min", "max", "pow", "mod", "div"):
        return f"{e.op}[{', '.join(to_text(a) for a in e.args)}]"
    sym = {"and": "^", "or": "|"}.get(e.op, e.op)
    return "(" + f" {sym} ".join(to_text(a) for a in e.args) + ")"


def _agg_text(e: Agg) -> str:
    vs = ", ".join(f"{_var_text(v)} : {t}" for v, t in e.vars)
    return f"{e.op}_{{{vs}}} [{to_text(e.body)}]"


_TEXT = by_node(
    "to_text",
    {
        Const: lambda e: (
            ("true" if e.value else "false") if isinstance(e.value, bool) else repr(e.value)
        ),
        Var: lambda e: _var_text(e.name),
        Obj: lambda e: e.name if e.name.startswith("@") else "@" + e.name,
        Fluent: _call_text,
        Action: _call_text,
        Op: _op_text,
        If: lambda e: f"if ({to_text(e.cond)}) then {to_text(e.then)} else {to_text(e.else_)}",
        Agg: _agg_text,
        Bernoulli: lambda e: f"Bernoulli({to_text(e.p)})",
        Discrete: lambda e: (
            "Discrete(" + ", ".join(f"{to_text(v)} : {to_text(p)}" for v, p in e.outcomes) + ")"
        ),
        Normal: lambda e: f"Normal({to_text(e.mean)}, {to_text(e.var)})",
        Uniform: lambda e: f"Uniform({to_text(e.low)}, {to_text(e.high)})",
    },
)
