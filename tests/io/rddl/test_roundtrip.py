"""Model -> RDDL -> model: pyRDDLGym parses the output, reading it back gives the same model,
and pyRDDLGym's simulator on the written files has the distributions of the original."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rospomdp.io.rddl import convert_to_rddl, read_rddl, write_rddl
from rospomdp.io.rddl.corpus import ippc_pomdp, problem
from rospomdp.io.rddl.pyrddl import PyRDDLSim
from rospomdp.model import interpreter as it
from rospomdp.model.check import check_model
from rospomdp.model.pomdp import Model
from tests.io.plp.conftest import needs_reference
from tests.io.rddl.helpers import TOY_PROB, compare_steps, write
from tests.model.toy import toy_model


def assert_same_model(a: Model, b: Model) -> None:
    ga, gb = a.grounding, b.grounding
    assert ga.state.keys == gb.state.keys
    assert ga.observ.keys == gb.observ.keys
    assert [x.name for x in ga.actions] == [x.name for x in gb.actions]
    assert a.types == b.types
    assert a.fluents == b.fluents
    assert a.actions == b.actions
    assert a.reward == b.reward
    assert a.goal == b.goal and a.terminal == b.terminal
    assert a.initial == b.initial
    assert a.nonfluent_values == b.nonfluent_values
    assert (a.horizon, a.discount, a.invalid_penalty) == (b.horizon, b.discount, b.invalid_penalty)


@pytest.mark.parametrize("name", [p.name for p in ippc_pomdp()])
def test_ippc_round_trip(name: str, tmp_path: Path) -> None:
    p = problem(name)
    m = read_rddl(p.folder, 1)
    dom, inst = write_rddl(m, tmp_path)
    m2 = read_rddl(tmp_path)
    check_model(m2)
    assert_same_model(m, m2)
    PyRDDLSim(tmp_path)  # pyRDDLGym compiles the written files


def test_toy_model_round_trip_is_exact(tmp_path: Path) -> None:
    m = toy_model()
    paths = convert_to_rddl(m, tmp_path)
    assert [q.name for q in paths] == ["domain.rddl", "instance.rddl"]
    m2 = read_rddl(tmp_path)
    assert_same_model(m, m2)
    # the goal pays once: it is a termination, and the reward term reads s'
    text = paths[0].read_text()
    assert "termination" in text and "holding'" in text


@needs_reference  # the original ROS-POMDP files
def test_ros_pomdp_toy_round_trip_keeps_initial_choice(tmp_path: Path) -> None:
    m = read_rddl(TOY_PROB)
    write_rddl(m, tmp_path)
    m2 = read_rddl(tmp_path)
    assert_same_model(m, m2)
    assert len(m2.initial.choices[0].options) == 3


def _pyrddl_vs_model(m: Model, folder: Path, states: list, n: int, seed: int) -> list[str]:
    ref = PyRDDLSim(folder, seed=seed)
    rng = np.random.default_rng(seed)
    g = m.grounding
    bad: list[str] = []
    for s in states:
        for a in g.actions:
            if not it.is_legal(m, s, a):
                continue
            bad += [
                f"{a.name}: {b}"
                for b in compare_steps(
                    lambda s=s, a=a: it.step(m, s, a, rng),
                    lambda s=s, a=a: ref.step(m, s, a),
                    n,
                    g.state.keys,
                    g.observ.size,
                )
            ]
    return bad


def test_written_toy_runs_like_the_model_in_pyrddlgym(tmp_path: Path) -> None:
    m = toy_model()
    write_rddl(m, tmp_path)
    worlds = [s for _, s in it.initial_worlds(m)]
    # and one where pick is legal, so the goal (reward 10, episode ends) is exercised
    s = dict(worlds[0])
    s.update({("at", (0,)): True, ("at", (1,)): False, ("can_at", (0,)): True})
    bad = _pyrddl_vs_model(m, tmp_path, worlds + [s], n=200, seed=4)
    assert bad == []


def test_written_tiny_runs_like_the_model_in_pyrddlgym(tmp_path: Path) -> None:
    m = read_rddl(write(tmp_path / "src"))
    write_rddl(m, tmp_path / "out")
    s = it.sample_initial_state(m, np.random.default_rng(0))
    assert _pyrddl_vs_model(m, tmp_path / "out", [s], n=300, seed=5) == []


@pytest.mark.slow
def test_written_sysadmin_runs_like_the_model_in_pyrddlgym(tmp_path: Path) -> None:
    m = read_rddl(problem("sysadmin").folder, 1)
    write_rddl(m, tmp_path)
    rng = np.random.default_rng(6)
    s = it.sample_initial_state(m, rng)
    s, *_ = it.step(m, s, m.grounding.actions[-1], rng)
    ref = PyRDDLSim(tmp_path, seed=6)
    g = m.grounding
    for a in (g.actions[0], g.actions[-1]):
        assert (
            compare_steps(
                lambda s=s, a=a: it.step(m, s, a, rng),
                lambda s=s, a=a: ref.step(m, s, a),
                400,
                g.state.keys,
                g.observ.size,
            )
            == []
        )
