"""One domain with the constructs the IPPC corpus does not use: enums, switch, UnnormDiscrete,
leveled interm fluents, int state fluents with bounds, termination, nested aggregations,
functions; checked against pyRDDLGym. (``otherwise`` and derived-fluents: pyRDDLGym parses
them but its simulator does not run them, so they are checked on our side only.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rospomdp.io.rddl import read_rddl, write_rddl
from rospomdp.io.rddl.pyrddl import PyRDDLSim
from rospomdp.model import interpreter as it
from rospomdp.model.check import check_model
from rospomdp.model.expr import Discrete, If, Op
from tests.io.rddl.helpers import compare_steps, write
from tests.io.rddl.test_roundtrip import assert_same_model

DOMAIN = """domain kitchen {
  requirements = { partially-observed, intermediate-nodes };
  types {
    cell : object;
    mood : {@calm, @busy, @wild};
  };
  pvariables {
    W(cell) : { non-fluent, real, default = 1.0 };
    START : { non-fluent, mood, default = @busy };
    dirty(cell) : { state-fluent, bool, default = false };
    m : { state-fluent, mood, default = @calm };
    count : { state-fluent, int, default = 0 };
    done : { state-fluent, bool, default = false };
    next-mood : { interm-fluent, mood, level = 1 };
    messy : { interm-fluent, bool, level = 1 };
    heard : { observ-fluent, mood };
    clean(cell) : { action-fluent, bool, default = false };
    stop : { action-fluent, bool, default = false };
  };
  cpfs {
    messy = exists_{?c : cell} [dirty(?c)];
    next-mood = switch (m) {
      case @calm : Discrete(mood, @busy : 0.2, @calm : 0.7, @wild : 0.1),
      case @busy : UnnormDiscrete(mood, @calm : 1.0, @busy : 2.0, @wild : 1.0),
      default : @busy
    };
    m' = next-mood;
    dirty'(?c) = if (clean(?c)) then Bernoulli(0.1)
                 else if (dirty(?c)) then true
                 else Bernoulli(min[0.9, 0.2 * W(?c)]);
    count' = max[0, min[5, count + (if (messy) then 1 else -1)]];
    done' = done | stop;
    heard = if (Bernoulli(0.8)) then m' else @wild;
  };
  reward = -(sum_{?c : cell} [W(?c) * dirty(?c)]) - abs[count - 2]
           + (if (forall_{?c : cell} [~dirty'(?c)]) then 3 else 0);
  termination { done; };
  action-preconditions { forall_{?c : cell} [clean(?c) => dirty(?c)]; };
}
"""

INSTANCE = """non-fluents kitchen_nf {
  domain = kitchen;
  objects { cell : {c1, c2, c3}; };
  non-fluents { W(c2) = 2.5; START = @wild; };
}
instance kitchen_inst {
  domain = kitchen;
  non-fluents = kitchen_nf;
  init-state { dirty(c1) = true; m = @busy; count = 2; };
  max-nondef-actions = 1;
  horizon = 30;
  discount = 0.95;
}
//@ bounds count = 0 .. 5;
"""


def _model(tmp: Path):  # type: ignore[no-untyped-def]
    folder = write(tmp, DOMAIN, INSTANCE)
    return folder, read_rddl(folder)


def test_constructs_lowered(tmp_path: Path) -> None:
    _, m = _model(tmp_path / "k")
    check_model(m)
    assert m.types["mood"].enum
    assert m.fluents["messy"].kind == "interm"
    assert m.fluents["m"].range == "mood" and m.fluents["count"].bounds == (0, 5)
    assert m.nonfluent_values == {("W", (1,)): 2.5, ("START", ()): 2}
    nm = m.fluents["next-mood"].cpf.expr  # type: ignore[union-attr]
    assert isinstance(nm, If) and isinstance(nm.then, Discrete)
    # UnnormDiscrete is normalised
    busy = nm.else_.then  # type: ignore[attr-defined]
    assert isinstance(busy, Discrete) and isinstance(busy.outcomes[0][1], Op)
    assert m.terminal is not None
    assert [a.name for a in m.grounding.actions] == [
        "clean(c1)",
        "clean(c2)",
        "clean(c3)",
        "stop",
        "noop",
    ]
    assert m.grounding.observ_sizes == (3,)


def test_constructs_match_pyrddlgym(tmp_path: Path) -> None:
    folder, m = _model(tmp_path / "k")
    ref = PyRDDLSim(folder, seed=21)
    rng = np.random.default_rng(21)
    g = m.grounding
    s0 = it.sample_initial_state(m, rng)
    s1 = dict(s0)
    s1[("m", ())] = 0  # calm: the Discrete with 'otherwise'
    s2 = dict(s0)
    s2[("m", ())] = 2  # wild: the default case
    bad = []
    for s in (s0, s1, s2):
        for a in g.actions:
            if it.is_legal(m, s, a):
                bad += [
                    f"{a.name}: {b}"
                    for b in compare_steps(
                        lambda s=s, a=a: it.step(m, s, a, rng),
                        lambda s=s, a=a: ref.step(m, s, a),
                        300,
                        g.state.keys,
                        g.observ.size,
                    )
                ]
    assert bad == []


def test_constructs_round_trip(tmp_path: Path) -> None:
    _, m = _model(tmp_path / "k")
    write_rddl(m, tmp_path / "out")
    m2 = read_rddl(tmp_path / "out")
    assert_same_model(m, m2)
    PyRDDLSim(tmp_path / "out")


def test_otherwise_and_derived(tmp_path: Path) -> None:
    from rospomdp.model.expr import Const

    dom = DOMAIN.replace(
        "case @calm : Discrete(mood, @busy : 0.2, @calm : 0.7, @wild : 0.1),",
        "case @calm : Discrete(mood, @busy : otherwise, @calm : 0.7, @wild : 0.1),",
    ).replace(
        "messy : { interm-fluent, bool, level = 1 };",
        "messy : { derived-fluent, bool, level = 1 };",
    )
    m = read_rddl(write(tmp_path / "o", dom, INSTANCE))
    assert m.fluents["messy"].kind == "interm"
    calm = m.fluents["next-mood"].cpf.expr.then  # type: ignore[union-attr]
    assert isinstance(calm, Discrete)
    p_busy = calm.outcomes[0][1]
    assert p_busy == Op("-", (Const(1.0), Op("+", (Const(0.7), Const(0.1)))))
    rng = np.random.default_rng(2)
    s = it.sample_initial_state(m, rng)
    s[("m", ())] = 0
    a = m.grounding.actions[m.grounding.action_index("noop")]
    draws = [it.step(m, s, a, rng)[0][("m", ())] for _ in range(2000)]
    from scipy.stats import chisquare

    counts = [draws.count(v) for v in (0, 1, 2)]
    assert chisquare(counts, [1400, 400, 200]).pvalue > 1e-3
