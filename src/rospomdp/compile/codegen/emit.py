"""Building blocks of generated source text: indented line blocks, the naming context of one
expression, literals, casts between the three value types, and the operator tables that map an
expression operator to its Python/numba spelling."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rospomdp.model.expr import Expr

#: value types of generated expressions, narrowest first (``join_types`` takes the wider)
VALUE_TYPES = ("bool", "int", "real")

#: operators whose value is a bool
COMPARE_OPS = frozenset({"==", "!=", "<", "<=", ">", ">="})
LOGIC_OPS = frozenset({"and", "or", "not", "=>", "<=>"})
#: operators whose value is real / int whatever their operands
REAL_OPS = frozenset({"/", "exp", "ln", "sqrt"})
INT_OPS = frozenset({"floor", "ceil", "round", "sgn"})

#: arithmetic on operands cast to their joined type (int or real): n-ary infix chains ...
INFIX = {"+": " + ", "*": " * "}
#: ... and fixed-arity templates over the cast operands ``{0}``, ``{1}``
ARITH = {
    "-": "({0} - {1})",
    "neg": "(-{0})",
    "min": "min({0}, {1})",
    "max": "max({0}, {1})",
    "abs": "abs({0})",
    "pow": "({0} ** {1})",
    "mod": "({0} % {1})",
    "div": "({0} // {1})",
}
#: functions of operands cast to real
REAL_FUNCS = {
    "/": "({0} / {1})",
    "exp": "math.exp({0})",
    "ln": "math.log({0})",
    "sqrt": "math.sqrt({0})",
    "floor": "np.int64(math.floor({0}))",
    "ceil": "np.int64(math.ceil({0}))",
    "round": "np.int64(round({0}))",
}
#: templates over the operand's own code (no cast)
RAW = {"sgn": "(1 if {0} > 0 else (-1 if {0} < 0 else 0))"}

#: operators that cannot fail or fault on any operand (an ``if`` arm made only of these may
#: be computed where its condition is false, see ``step.speculable``)
SAFE_OPS = frozenset({"+", "-", "*", "/", "neg", "min", "max", "abs"}) | LOGIC_OPS | COMPARE_OPS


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


def lit(v: bool | int | float) -> str:
    """A Python literal of a constant (``np.nan``/``np.inf`` for the non-finite floats)."""
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, int):
        return str(v)
    if math.isnan(v):
        return "np.nan"
    if math.isinf(v):
        return "np.inf" if v > 0 else "(-np.inf)"
    return repr(float(v))


def join_types(a: str, b: str) -> str:
    """The wider of two value types."""
    return a if VALUE_TYPES.index(a) >= VALUE_TYPES.index(b) else b


_BOOL_LITERALS = {"int": {"True": "1", "False": "0"}, "real": {"True": "1.0", "False": "0.0"}}


def cast(code: str, frm: str, to: str) -> str:
    """``code`` (of value type ``frm``) as value type ``to``."""
    if frm == to:
        return code
    if code in ("True", "False"):
        return _BOOL_LITERALS[to][code]
    if to == "int":
        return f"np.int64({code})"
    if to == "real":
        return f"np.float64({code})"
    return f"({code} != 0)"


def int_array(vals: list[int]) -> str:
    return "np.array([" + ", ".join(str(int(v)) for v in vals) + "], dtype=np.int64)"


def float_array(vals: list[float]) -> str:
    return "np.array([" + ", ".join(lit(float(v)) for v in vals) + "], dtype=np.float64)"


def ident(name: str) -> str:
    """A Python identifier made from a fluent name."""
    return "".join(c if c.isalnum() else "_" for c in name)
