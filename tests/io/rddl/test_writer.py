"""The writer on PLP-built models and on what plain RDDL cannot say."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rospomdp.errors import ModelError
from rospomdp.io.loader import load_model
from rospomdp.io.rddl import read_rddl, write_rddl
from rospomdp.io.rddl.pyrddl import PyRDDLSim
from rospomdp.io.rddl.writer import render
from rospomdp.model import interpreter as it
from rospomdp.model.expr import Const, Discrete, Obj
from rospomdp.model.pomdp import CPF, TypeDef
from tests.io.rddl.helpers import compare_steps
from tests.io.rddl.test_roundtrip import assert_same_model
from tests.model.toy import toy_model

ROOT = Path(__file__).resolve().parents[3]
ARMADILLO = ROOT / "examples" / "armadillo"


def test_armadillo_plp_model_round_trips(tmp_path: Path) -> None:
    m = load_model(ARMADILLO)
    write_rddl(m, tmp_path)
    m2 = read_rddl(tmp_path)
    assert_same_model(m, m2)
    assert m2.content_hash == m.content_hash
    assert m2.actions["sense_object"].meta == m.actions["sense_object"].meta


def test_shipped_armadillo_rddl_is_current(tmp_path: Path) -> None:
    """examples/armadillo-rddl is what the writer makes of examples/armadillo today."""
    m = load_model(ARMADILLO)
    dom, inst = render(m)
    shipped = ROOT / "examples" / "armadillo-rddl"
    assert (shipped / "domain.rddl").read_text() == dom
    assert (shipped / "instance.rddl").read_text() == inst
    assert load_model(shipped).content_hash == m.content_hash


@pytest.mark.slow
def test_written_armadillo_runs_like_the_plp_model_in_pyrddlgym(tmp_path: Path) -> None:
    m = load_model(ARMADILLO)
    write_rddl(m, tmp_path)
    ref = PyRDDLSim(tmp_path, seed=9)
    rng = np.random.default_rng(9)
    g = m.grounding
    bad = []
    for _, s in it.initial_worlds(m):
        legal = [a for a in g.actions if it.is_legal(m, s, a)]
        for a in legal[:2]:
            bad += compare_steps(
                lambda s=s, a=a: it.step(m, s, a, rng),
                lambda s=s, a=a: ref.step(m, s, a),
                150,
                g.state.keys,
                g.observ.size,
            )
    assert bad == []


def test_names_pyrddlgym_rejects_are_refused(tmp_path: Path) -> None:
    m = toy_model()
    bad = replace(m, types={**m.types, "loc": TypeDef("loc", ("a", "b", "c d"))})
    with pytest.raises(ModelError, match="'c d' is not a valid RDDL identifier"):
        write_rddl(bad, tmp_path)
    kw = replace(m, types={**m.types, "loc": TypeDef("loc", ("a", "b", "if"))})
    with pytest.raises(ModelError, match="'if' is not a valid RDDL identifier"):
        write_rddl(kw, tmp_path)


def test_discrete_over_ints_is_refused(tmp_path: Path) -> None:
    m = toy_model()
    f = m.fluents["seen"]
    odd = replace(
        f, range="int", cpf=CPF((), Discrete(((Const(1), Const(0.5)), (Const(2), Const(0.5)))))
    )
    with pytest.raises(ModelError, match="Discrete over non-enum values"):
        write_rddl(replace(m, fluents={**m.fluents, "seen": odd}), tmp_path)


def test_object_literals_and_shared_enum_values(tmp_path: Path) -> None:
    """An object type used as a literal is written as an enum, shared value names renamed;
    pyRDDLGym simulates the result and reading it back restores the model."""
    m = toy_model()
    f = m.fluents["seen"]
    types = {**m.types, "other_obs": TypeDef("other_obs", ("seen", "a"), enum=True)}
    lit = replace(f, cpf=CPF((), Discrete(((Obj("sense_obs", "seen"), Const(1.0)),))))
    m2 = replace(m, types=types, fluents={**m.fluents, "seen": lit})
    dom, inst = write_rddl(m2, tmp_path)
    text = dom.read_text()
    assert "sense_obs-seen" in text and "other_obs-seen" in text
    assert "//@ values sense_obs = none, seen, unseen;" in inst.read_text()
    back = read_rddl(tmp_path)
    assert back.types == m2.types
    PyRDDLSim(tmp_path)


def test_model_without_noop_forbids_no_action(tmp_path: Path) -> None:
    m = toy_model()
    dom, _ = write_rddl(m, tmp_path)
    assert "| (exists_{?l : loc} [pick(?l)]))" in dom.read_text()
    m2 = read_rddl(tmp_path)
    assert "noop" not in m2.actions
    s = it.sample_initial_state(m, np.random.default_rng(0))
    ref = PyRDDLSim(tmp_path)
    assert not ref.sim.check_action_preconditions(ref.actions_for(None), silent=True)
    a = m.grounding.actions[m.grounding.action_index("move(a)")]
    assert it.is_legal(m, s, a)
    assert ref.sim.check_action_preconditions(ref.actions_for(a), silent=True)


def test_what_rddl_cannot_say_is_refused(tmp_path: Path) -> None:
    from rospomdp.model.expr import Fluent, If, Op

    m = toy_model()
    r = Op(
        "+",
        (
            m.reward,
            If(Op("==", (Fluent("seen"), Obj("sense_obs", "seen"))), Const(1.0), Const(0.0)),
        ),
    )
    with pytest.raises(ModelError, match="the reward reads observ fluent 'seen'"):
        write_rddl(replace(m, reward=r), tmp_path)
    ok = m.fluents["ok"]
    primed = replace(ok, cpf=CPF((), Fluent("holding", (), primed=True)))
    with pytest.raises(ModelError, match="interm 'ok' reads next-state fluent 'holding'"):
        write_rddl(replace(m, fluents={**m.fluents, "ok": primed}), tmp_path)
    from rospomdp.model.pomdp import Goal

    with pytest.raises(ModelError, match="goal or terminal condition reading interm"):
        write_rddl(replace(m, goal=Goal(Fluent("ok"), 1.0)), tmp_path)
