"""pyRDDLGym expressions -> the model's expression IR.

pyRDDLGym's ``Expression`` nodes are ``(etype, args)`` trees without source positions; a
construct we cannot represent is refused through ``refuse`` (which finds it in the source).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NoReturn

from pyRDDLGym.core.parser.expr import Expression

from rospomdp.errors import ModelError, SourceRef, did_you_mean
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
    and_,
    is_stochastic,
    or_,
)

#: pyRDDLGym function names -> IR operators.
FUNCS = {
    "abs": "abs",
    "sgn": "sgn",
    "round": "round",
    "floor": "floor",
    "ceil": "ceil",
    "exp": "exp",
    "ln": "ln",
    "sqrt": "sqrt",
    "min": "min",
    "max": "max",
    "pow": "pow",
    "div": "div",
    "mod": "mod",
}
AGGS = {
    "sum": "sum",
    "prod": "prod",
    "forall": "forall",
    "exists": "exists",
    "minimum": "min",
    "maximum": "max",
}
AGG_KEYWORD = {"minimum": "min", "maximum": "max"}
ARITH = {"+": "+", "-": "-", "*": "*", "/": "/"}
REL = {">=": ">=", "<=": "<=", "<": "<", ">": ">", "==": "==", "~=": "!="}

#: Locates a construct for an error: (regex to search for in the source) -> SourceRef or None.
Locator = Callable[[str], SourceRef | None]


class Lowerer:
    """Lowers expressions of one lifted model; ``where`` names what is being lowered."""

    def __init__(self, model: Any, locate: Locator, default_src: SourceRef):
        self.m = model
        self.locate = locate
        self.default_src = default_src

    def refuse(self, what: str, pattern: str, hint: str | None = None) -> NoReturn:
        src = self.locate(pattern) or self.default_src
        raise ModelError(f"{what} is not supported", src, hint)

    # -- names ------------------------------------------------------------------------------
    def obj(self, name: str) -> Obj | None:
        bare = name.lstrip("@$")
        t = self.m.object_to_type.get(bare)
        return Obj(t, bare) if t is not None else None

    def arg(self, a: Any) -> Expr:
        if isinstance(a, Expression):
            return self.lower(a)
        if isinstance(a, str):
            if a.startswith("?"):
                return Var(a)
            o = self.obj(a)
            if o is not None:
                return o
            raise ModelError(
                f"'{a}' is neither a variable (?x) nor a declared object",
                self.locate(r"\b" + _re(a) + r"\b") or self.default_src,
                did_you_mean(a.lstrip("@$"), self.m.object_to_type),
            )
        raise ModelError(f"unexpected argument {a!r}", self.default_src)

    # -- expressions --------------------------------------------------------------------------
    def lower(self, e: Any) -> Expr:
        """The IR of a pyRDDLGym expression: one handler per expression kind (``_LOWER``)."""
        if not isinstance(e, Expression):
            raise ModelError(f"unexpected expression {e!r}", self.default_src)
        kind, op = e.etype
        handler = _LOWER.get(kind)
        if handler is None:
            self.refuse(f"the construct {kind} '{op}'", r"\b" + _re(str(op)) + r"\b")
        return handler(self, op, e.args)

    def constant(self, op: str, v: Any) -> Expr:
        if isinstance(v, bool):
            return Const(bool(v))
        if isinstance(v, int):
            return Const(int(v))
        return Const(float(v))

    def arithmetic(self, op: str, args: Any) -> Expr:
        xs = [self.lower(a) for a in args]
        if op == "-" and len(xs) == 1:
            x = xs[0]
            if isinstance(x, Const) and not isinstance(x.value, bool):
                return Const(-x.value)
            return Op("neg", (x,))
        if op in ("+", "*") and len(xs) >= 2:
            return Op(op, tuple(_flat(op, xs)))
        if len(xs) != 2:
            self.refuse(f"'{op}' with {len(xs)} operands", _re(op))
        return Op(ARITH[op], tuple(xs))

    def boolean(self, op: str, args: Any) -> Expr:
        xs = [self.lower(a) for a in args]
        if op == "~":
            return Op("not", (xs[0],))
        if op in ("^", "&"):
            return and_(*_flat("and", xs)) if len(xs) > 1 else xs[0]
        if op == "|":
            return or_(*_flat("or", xs)) if len(xs) > 1 else xs[0]
        return Op(op, tuple(xs))

    def relational(self, op: str, args: Any) -> Expr:
        xs = [self.lower(a) for a in args]
        return Op(REL[op], tuple(xs))

    def func(self, op: str, args: Any) -> Expr:
        if op not in FUNCS:
            self.refuse(
                f"the function '{op}'",
                r"\b" + _re(op) + r"\s*\[",
                "supported: " + ", ".join(sorted(FUNCS)),
            )
        return Op(FUNCS[op], tuple(self.lower(a) for a in args))

    def aggregation(self, op: str, args: Any) -> Expr:
        if op not in AGGS:
            self.refuse(
                f"the aggregation '{op}'",
                r"\b" + _re(op) + r"_\s*\{",
                "supported: sum, prod, forall, exists, min, max",
            )
        *tvars, body = args
        vs = tuple((v, t) for _, (v, t) in tvars)
        return Agg(AGGS[op], vs, self.lower(body))

    def control(self, op: str, args: Any) -> Expr:
        if op == "if":
            c, t, f = args
            return If(self.lower(c), self.lower(t), self.lower(f))
        return self.switch(args)

    def unsupported(self, kind: str, op: str) -> NoReturn:
        pat = {"pyfunc": r"\$\s*" + _re(op)}.get(kind, r"\b" + _re(op) + r"\b")
        self.refuse(f"the {kind} construct '{op}'", pat)

    def pvar(self, name: str, params: list[Any]) -> Expr:
        kinds = self.m.variable_types
        if name.startswith("?") and not params:
            return Var(name)
        if name not in kinds:
            o = self.obj(name) if not params else None
            if o is not None:
                return o
            base = name.rstrip("'")
            known = [n for n in kinds if not n.endswith("'")] + list(self.m.object_to_type)
            raise ModelError(
                f"undefined variable '{base}'",
                self.locate(r"\b" + _re(base) + r"\b") or self.default_src,
                did_you_mean(base, known),
            )
        args = tuple(self.arg(a) for a in params)
        kind = kinds[name]
        if kind == "action-fluent":
            return Action(name, args)
        if kind == "next-state-fluent":
            return Fluent(name[:-1], args, primed=True)
        return Fluent(name, args)

    def switch(self, args: Any) -> Expr:
        subject = self.lower(args[0])
        if is_stochastic(subject):
            self.refuse(
                "a switch over a random expression",
                r"\bswitch\b",
                "assign the random value to an interm-fluent and switch on that",
            )
        cases: list[tuple[Expr, Expr]] = []
        default: Expr | None = None
        for tag, body in args[1:]:
            if tag == "default":
                default = self.lower(body)
                continue
            value, expr = body
            v = self.arg(value) if isinstance(value, str) else self.lower(value)
            cases.append((v, self.lower(expr)))
        if default is None:
            if not cases:
                self.refuse("an empty switch", r"\bswitch\b")
            *cases, (_, default) = cases
        out = default
        for v, expr in reversed(cases):
            out = If(Op("==", (subject, v)), expr, out)
        return out

    def random(self, op: str, args: Any) -> Expr:
        if op in ("KronDelta", "DiracDelta"):
            return self.lower(args[0])
        if op == "Bernoulli":
            return Bernoulli(self.lower(args[0]))
        if op == "Normal":
            return Normal(self.lower(args[0]), self.lower(args[1]))
        if op == "Uniform":
            return Uniform(self.lower(args[0]), self.lower(args[1]))
        if op in ("Discrete", "UnnormDiscrete"):
            (_, enum_type), *cases = args
            outs: list[tuple[Expr, Expr | None]] = []
            for _, (value, p) in cases:
                o = self.obj(value)
                if o is None or o.type != enum_type:
                    raise ModelError(
                        f"'{value}' is not a value of '{enum_type}' in Discrete",
                        self.locate(_re(value)) or self.default_src,
                    )
                outs.append((o, None if isinstance(p, str) else self.lower(p)))
            rest = [p for _, p in outs if p is not None]
            if len(rest) < len(outs) - 1:
                self.refuse("more than one 'otherwise' in Discrete", r"\botherwise\b")
            if op == "UnnormDiscrete":
                if len(rest) < len(outs):
                    self.refuse("'otherwise' in UnnormDiscrete", r"\bUnnormDiscrete\b")
                total = Op("+", tuple(rest)) if len(rest) > 1 else rest[0]
                return Discrete(tuple((v, Op("/", (p, total))) for v, p in outs if p is not None))
            filled: list[tuple[Expr, Expr]] = []
            for v, p in outs:
                if p is None:  # otherwise: the remaining mass
                    others = [q for _, q in outs if q is not None]
                    s = Op("+", tuple(others)) if len(others) > 1 else others[0]
                    p = Op("-", (Const(1.0), s))
                if not (isinstance(p, Const) and p.value == 0):  # listed with probability 0
                    filled.append((v, p))
            return Discrete(tuple(filled))
        self.refuse(
            f"the distribution '{op}'",
            r"\b" + _re(op) + r"\s*[\(_]",
            "supported: Bernoulli, Discrete, UnnormDiscrete, KronDelta, DiracDelta, "
            "Normal, Uniform",
        )


#: pyRDDLGym expression kind -> its handler (operator, arguments) -> IR
_LOWER: dict[str, Callable[[Lowerer, Any, Any], Expr]] = {
    "constant": Lowerer.constant,
    "pvar": lambda lw, op, args: lw.pvar(args[0], args[1] or []),
    "arithmetic": Lowerer.arithmetic,
    "boolean": Lowerer.boolean,
    "relational": Lowerer.relational,
    "func": Lowerer.func,
    "aggregation": Lowerer.aggregation,
    "control": Lowerer.control,
    "randomvar": Lowerer.random,
    "randomvector": lambda lw, op, args: lw.unsupported("randomvector", op),
    "matrix": lambda lw, op, args: lw.unsupported("matrix", op),
    "pyfunc": lambda lw, op, args: lw.unsupported("pyfunc", op),
}


def _flat(op: str, xs: list[Expr]) -> list[Expr]:
    """Operands of a left-nested chain ``(a op b) op c`` as one list."""
    out: list[Expr] = []
    for x in xs:
        if isinstance(x, Op) and x.op == op:
            out.extend(x.args)
        else:
            out.append(x)
    return out


def _re(s: str) -> str:
    import re

    return re.escape(s)
