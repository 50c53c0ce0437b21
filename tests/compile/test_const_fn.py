"""``tables.const_fn`` (the generator's guard evaluator, built once per guard) gives what
``const_value`` gives, value for value and exception for exception, on every binding."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from rospomdp.compile.codegen.tables import NOT_CONSTANT, const_fn, const_value
from rospomdp.io.rddl import read_rddl
from rospomdp.model.expr import Agg, Const, Expr, Fluent, If, Obj, Op, Var
from rospomdp.model.pomdp import Model

DOMAIN = """domain guards {
  types { box : object; };
  pvariables {
    NEAR(box, box) : { non-fluent, bool, default = false };
    W(box) : { non-fluent, int, default = 2 };
    LINK(box, box, box) : { non-fluent, bool, default = false };
    open(box) : { state-fluent, bool, default = false };
    seen(box) : { observ-fluent, bool };
    poke(box) : { action-fluent, bool, default = false };
  };
  cpfs {
    open'(?b) = if (poke(?b)) then true else open(?b);
    seen(?b) = open'(?b);
  };
  reward = sum_{?b : box} [open(?b)];
}
"""
INSTANCE = """non-fluents guards_nf {
  domain = guards;
  objects { box : {b1, b2, b3}; };
  non-fluents { NEAR(b1, b2) = true; NEAR(b3, b1) = true; W(b3) = 0; LINK(b1, b2, b3) = true; };
}
instance guards_inst {
  domain = guards;
  non-fluents = guards_nf;
  max-nondef-actions = 1;
  horizon = 5;
  discount = 0.9;
}
"""

X, Y, Z = Var("?x"), Var("?y"), Var("?z")
EXPRS: list[Expr] = [
    Op("and", (Fluent("NEAR", (X, Y)), Op("!=", (X, Y)))),
    If(Op(">", (Fluent("W", (X,)), Const(1))), Op("+", (X, Y)), Const(7)),
    Op("/", (Const(6), Fluent("W", (Y,)))),  # W(b3) = 0: ZeroDivisionError there only
    Op("or", (Fluent("LINK", (X, Y, Z)), Op("==", (Obj("box", "b2"), Z)))),
    Agg("sum", (("?c", "box"),), Op("*", (Var("?c"), Fluent("W", (X,))))),
    Op("==", (Obj("box", "b9"), X)),  # an unknown object: raises where evaluated
    If(Op("==", (X, Const(0))), Const(1), Fluent("NOPE", (X,))),  # KeyError off one branch
    Op("not", (Fluent("LINK", (Z, Y, X)),)),
]


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Model:
    d: Path = tmp_path_factory.mktemp("guards")
    (d / "domain.rddl").write_text(DOMAIN)
    (d / "instance.rddl").write_text(INSTANCE)
    return read_rddl(d)


def outcome(f, *args):  # type: ignore[no-untyped-def]
    try:
        return ("value", f(*args))
    except (*NOT_CONSTANT, KeyError) as ex:
        return ("raised", type(ex))


@pytest.mark.parametrize("k", range(len(EXPRS)))
def test_const_fn_agrees_with_const_value(model: Model, k: int) -> None:
    e = EXPRS[k]
    fn = const_fn(model, e)
    seen = set()
    for x, y, z in itertools.product(range(3), repeat=3):
        b = {"?x": x, "?y": y, "?z": z}
        want = outcome(const_value, model, e, b)
        assert outcome(fn, b) == want, (e, b)
        seen.add(want[0])
    if k in (2, 6):
        assert seen == {"value", "raised"}  # both paths were exercised
