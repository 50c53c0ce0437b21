"""Every expression walker has one handler per node type, and a new node type without its
handlers fails loudly (see the docstring of ``rospomdp.model.expr``)."""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass

import pytest

from rospomdp.io.rddl import writer
from rospomdp.model import expr as ex
from rospomdp.model.rewrite import rebuild
from rospomdp.model.simplify import AGG_VALUE, OP_VALUE

#: the modules that build a walker table, and the walkers they build
WALKER_MODULES = {
    "rospomdp.model.expr": {"to_text"},
    "rospomdp.model.rewrite": {"rebuild"},
    "rospomdp.model.interpreter": {"interpreter"},
    "rospomdp.model.simplify": {"simplify"},
    "rospomdp.model.check": {"check"},
    "rospomdp.io.rddl.writer": {"rddl writer"},
    "rospomdp.compile.codegen.expr": {"codegen"},
    "rospomdp.compile.codegen.exprtypes": {"codegen types"},
    "rospomdp.compile.codegen.tables": {"codegen constants"},
}

#: one instance of each node type
SAMPLES: list[ex.Expr] = [
    ex.Const(1.5),
    ex.Var("?r"),
    ex.Obj("room", "hall"),
    ex.Fluent("at", (ex.Var("?r"),), primed=True),
    ex.Action("go", (ex.Obj("room", "hall"),)),
    ex.Op("+", (ex.Const(1), ex.Const(2))),
    ex.If(ex.TRUE, ex.Const(1), ex.Const(2)),
    ex.Agg("sum", (("?r", "room"),), ex.Const(1)),
    ex.Bernoulli(ex.Const(0.5)),
    ex.Discrete(((ex.TRUE, ex.Const(0.25)), (ex.FALSE, ex.Const(0.75)))),
    ex.Normal(ex.Const(0.0), ex.Const(1.0)),
    ex.Uniform(ex.Const(0.0), ex.Const(1.0)),
]


def test_nodes_lists_every_node_class() -> None:
    defined = {
        c
        for _, c in inspect.getmembers(ex, inspect.isclass)
        if issubclass(c, ex.Expr) and c is not ex.Expr
    }

    def below(c: type) -> set[type]:
        subs = [d for d in c.__subclasses__() if d.__module__ != __name__]  # not Newcomer
        return {s for d in subs for s in {d} | below(d)}

    assert set(ex.NODES) == defined
    assert below(ex.Expr) == defined, "a node class outside model/expr.py"
    assert {type(s) for s in SAMPLES} == defined


def test_every_walker_has_one_handler_per_node() -> None:
    for module in WALKER_MODULES:
        importlib.import_module(module)
    assert set(ex.WALKERS) == set().union(*WALKER_MODULES.values())
    for name, table in ex.WALKERS.items():
        assert set(table) == set(ex.NODES), name


def test_a_walker_without_a_handler_is_refused_by_name() -> None:
    with pytest.raises(TypeError, match=r"'half': no handler for Var, Obj, Fluent"):
        ex.by_node("half", {ex.Const: str})
    assert "half" not in ex.WALKERS


def test_a_new_node_type_fails_every_walker(monkeypatch: pytest.MonkeyPatch) -> None:
    """What adding a class to ``NODES`` does: each existing table is refused, naming it."""

    @dataclass(frozen=True)
    class Newcomer(ex.Expr):
        pass

    for module in WALKER_MODULES:
        importlib.import_module(module)
    tables = dict(ex.WALKERS)
    with pytest.raises(TypeError, match="not nodes: Newcomer"):
        ex.by_node("extra", {**tables["to_text"], Newcomer: str})
    monkeypatch.setattr(ex, "NODES", (*ex.NODES, Newcomer))
    monkeypatch.setattr(ex, "WALKERS", {})
    for name, table in tables.items():
        with pytest.raises(TypeError, match=f"'{name}': no handler for Newcomer"):
            ex.by_node(name, table)


def test_rebuild_and_to_text_handle_every_node() -> None:
    for e in SAMPLES:
        assert rebuild(e, lambda c: c) == e
        assert ex.to_text(e)
    assert ex.to_text(SAMPLES[3]) == "at'(?r)"


def test_operator_tables_cover_every_operator() -> None:
    assert set(OP_VALUE) == set(ex.OPS)
    assert set(AGG_VALUE) == set(ex.AGGREGATES)
    written = {"not", "neg"} | set(writer.NARY) | set(writer.INFIX) | set(writer.FUNC)
    assert written == set(ex.OPS)
