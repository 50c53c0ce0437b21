"""Our reference interpreter against pyRDDLGym's own simulator: same state, same action,
the same distributions of next state, observation, reward and termination (fixed seeds)."""

from __future__ import annotations

import numpy as np
import pytest

from rospomdp.io.rddl import read_rddl
from rospomdp.io.rddl.corpus import problem
from rospomdp.io.rddl.pyrddl import PyRDDLSim
from rospomdp.model import interpreter as it
from tests.io.rddl.helpers import compare_steps, write


def _states(model, rng, n_states: int, walk: int):  # type: ignore[no-untyped-def]
    """States reached by a few random legal steps from the initial belief."""
    out = []
    g = model.grounding
    for _ in range(n_states):
        s = it.sample_initial_state(model, rng)
        for _ in range(walk):
            legal = [a for a in g.actions if it.is_legal(model, s, a)]
            s, _, _, done = it.step(model, s, legal[rng.integers(len(legal))], rng)
            if done:
                break
        out.append(s)
    return out


def _diff(path, instance, n: int, n_states: int = 1, n_actions: int = 2, seed: int = 0):  # type: ignore[no-untyped-def]
    m = read_rddl(path, instance)
    ref = PyRDDLSim(path, instance, seed=seed + 1)
    rng = np.random.default_rng(seed)
    g = m.grounding
    failures = []
    for s in _states(m, rng, n_states, walk=3):
        legal = [a for a in g.actions if it.is_legal(m, s, a)]
        picks = [
            legal[i] for i in rng.choice(len(legal), min(n_actions, len(legal)), replace=False)
        ]
        for a in picks:
            bad = compare_steps(
                lambda s=s, a=a: it.step(m, s, a, rng),
                lambda s=s, a=a: ref.step(m, s, a),
                n,
                g.state.keys,
                g.observ.size,
            )
            failures += [f"{a.name}: {b}" for b in bad]
    return failures


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sysadmin", "elevators", "crossing_traffic"])
def test_interpreter_matches_pyrddlgym_on_ippc(name: str) -> None:
    p = problem(name)
    assert _diff(p.folder, 1, n=500) == []


def test_interpreter_matches_pyrddlgym_on_tiny(tmp_path) -> None:  # type: ignore[no-untyped-def]
    folder = write(tmp_path / "tiny")
    assert _diff(folder, None, n=400, n_states=2, n_actions=3) == []


def test_differential_check_detects_a_difference(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The check is not vacuous: a model whose Bernoulli differs from the file is caught."""
    from dataclasses import replace

    from rospomdp.model.expr import Bernoulli, Const, Fluent, If, Var
    from rospomdp.model.pomdp import CPF

    folder = write(tmp_path / "tiny")
    m = read_rddl(folder)
    f = m.fluents["seen"]
    wrong = replace(
        f,
        cpf=CPF(
            f.cpf.vars,
            If(
                Fluent("open", (Var("?b"),), True),  # type: ignore[union-attr]
                Bernoulli(Const(0.7)),
                Const(False),
            ),
        ),
    )
    m2 = replace(m, fluents={**m.fluents, "seen": wrong})
    ref = PyRDDLSim(folder, seed=3)
    rng = np.random.default_rng(3)
    s = it.sample_initial_state(m2, rng)
    a = m2.grounding.actions[0]
    bad = compare_steps(
        lambda s=s, a=a: it.step(m2, s, a, rng),
        lambda s=s, a=a: ref.step(m2, s, a),
        400,
        m2.grounding.state.keys,
        m2.grounding.observ.size,
    )
    assert any(b.startswith("obs") for b in bad)
