"""An initial-state domain that draws state fluents directly: independent draws become
independent facts of the belief (no joint enumeration), and the belief samples what
pyRDDLGym's simulator of the init domain samples (chi-square)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from rospomdp.io.rddl import read_rddl
from rospomdp.io.rddl.pyrddl import PyRDDLSim
from rospomdp.model import interpreter as it
from tests.io.rddl.helpers import DOMAIN, INSTANCE, same_distribution, write

INIT_DOMAIN = """domain tiny_init {
  types {
    box : object;
    grade : {@low, @high};
  };
  pvariables {
    open(box) : { state-fluent, bool, default = false };
    lvl : { state-fluent, grade, default = @low };
    coin : { interm-fluent, bool };
    go : { action-fluent, bool, default = false };
  };
  cpfs {
    coin = Bernoulli(0.4);
    OPEN_CPF
    lvl' = Discrete(grade, @low : 0.25, @high : 0.75);
  };
  reward = 0;
}
"""

INIT_INSTANCE = """non-fluents tiny_init_nf {
  domain = tiny_init;
  objects { box : {BOXES}; };
}
instance tiny_init_inst {
  domain = tiny_init;
  non-fluents = tiny_init_nf;
  max-nondef-actions = 1;
  horizon = 1;
  discount = 1.0;
}
"""


def _models(
    tmp_path: Path, open_cpf: str, boxes: int = 3, domain: str = DOMAIN
) -> tuple[Path, Path]:
    names = ", ".join(f"b{i + 1}" for i in range(boxes))
    main = write(
        tmp_path / "main", domain, INSTANCE.replace("box : {b1, b2, b3}", f"box : {{{names}}}")
    )
    init = write(
        tmp_path / "main" / "init",
        INIT_DOMAIN.replace("OPEN_CPF", open_cpf),
        INIT_INSTANCE.replace("BOXES", names),
    )
    return main, init


def _compare(main: Path, init: Path, n: int = 3000) -> None:
    model = read_rddl(main)
    keys = model.grounding.state.keys
    rng = np.random.default_rng(11)
    ours = []
    for _ in range(n):
        s = it.sample_initial_state(model, rng)
        ours.append(tuple(s[k] for k in keys))
    sim = PyRDDLSim(init, seed=5)
    init_model = read_rddl(init, initial_state=False)
    start = it.default_state(init_model)
    theirs = []
    for _ in range(n):
        nxt, _, _, _ = sim.step(init_model, start, None)
        theirs.append(tuple(nxt[k] for k in keys))
    assert len(set(theirs)) > 2
    p = same_distribution(ours, theirs, 1e-3)
    assert p > 1e-3, p


def test_independent_direct_draws_become_independent_facts(tmp_path: Path):
    main, init = _models(tmp_path, "open'(?b) = Bernoulli(0.3);")
    model = read_rddl(main)
    b = model.initial.bernoulli
    assert [(f.fluent, f.args, f.p) for f in b] == [
        ("open", ("b1",), 0.3),
        ("open", ("b2",), 0.3),
        ("open", ("b3",), 0.3),
    ]
    assert [len(c.options) for c in model.initial.choices] == [2]  # lvl alone, not 2 * 2^3
    weights = {o.assignments[0].value: o.weight for o in model.initial.choices[0].options}
    assert weights == {0: 0.25, 1: 0.75}
    _compare(main, init)


def test_many_independent_draws_are_not_enumerated(tmp_path: Path):
    main, _ = _models(tmp_path, "open'(?b) = Bernoulli(0.5);", boxes=40)
    t0 = time.perf_counter()
    model = read_rddl(main)  # 2^40 joint worlds if they were enumerated
    assert time.perf_counter() - t0 < 60
    assert len(model.initial.bernoulli) == 40


def test_draws_correlated_through_an_interm_are_enumerated(tmp_path: Path):
    main, init = _models(tmp_path, "open'(?b) = coin;")
    model = read_rddl(main)
    assert not model.initial.bernoulli
    sizes = sorted(len(c.options) for c in model.initial.choices)
    assert sizes == [2, 2]  # coin (every open equal) and lvl, each its own choice
    _compare(main, init)


def test_compiled_initial_state_samples_the_independent_facts(tmp_path: Path):
    from rospomdp.compile import compile_model
    from tests.compile.harness import compare_init

    # the compiler reads next-state fluents only in observations: lvl' reads open, not open'
    domain = DOMAIN.replace("[open'(?b)]) then @high", "[open(?b)]) then @high")
    assert domain != DOMAIN
    main, _ = _models(tmp_path, "open'(?b) = Bernoulli(0.3);", domain=domain)
    cm = compile_model(read_rddl(main), cache_dir=str(tmp_path / "cache"))
    p = compare_init(cm, 3000, seed=4)
    assert p is None or p > 1e-3, p
