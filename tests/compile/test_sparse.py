"""Sparse iteration of aggregates guarded by a constant (codegen ``try_sparse``): the compiled
step must behave as the dense loops and the interpreter do. Where the guarded body draws
nothing (or draws only where the guard holds, as the dense short-circuit does) sparse and dense
code consume the same random numbers, so they agree draw for draw; everywhere the
distributions agree with the reference interpreter (chi-square)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rospomdp.compile import compile_model
from rospomdp.compile.codegen import aggregates, generate
from rospomdp.compile.codegen.expr import ExprEmitter
from rospomdp.compile.rng import seed_stream
from rospomdp.io.rddl import read_rddl
from rospomdp.model.expr import Agg, Const, Fluent, If, Op, Var, and_
from tests.compile.harness import differential, reachable_states

# node n1 is linked from every node (``forall [LINK ^ on]`` can hold), n4 from none (the
# empty list: exists -> false, forall -> true, sum -> 0, prod -> 1), NEVER holds nowhere;
# NEXT is functional (one successor, none for n5; one predecessor, none for n1): index tables.
DOMAIN = """domain sparse_guard {
  types { node : object; };
  pvariables {
    LINK(node, node) : { non-fluent, bool, default = false };
    SOURCE(node) : { non-fluent, bool, default = false };
    NEVER(node) : { non-fluent, bool, default = false };
    W(node) : { non-fluent, real, default = 0.0 };
    NEXT(node, node) : { non-fluent, bool, default = false };
    on(node) : { state-fluent, bool, default = false };
    any(node) : { state-fluent, bool, default = false };
    all(node) : { state-fluent, bool, default = false };
    full(node) : { state-fluent, bool, default = false };
    some(node) : { state-fluent, bool, default = false };
    noisy(node) : { state-fluent, bool, default = false };
    weak(node) : { state-fluent, bool, default = false };
    ahead(node) : { state-fluent, bool, default = false };
    behind(node) : { state-fluent, bool, default = false };
    seen(node) : { observ-fluent, bool };
    flip(node) : { action-fluent, bool, default = false };
  };
  cpfs {
    on'(?x) = if (flip(?x)) then ~on(?x)
              else Bernoulli(0.05 + 0.15 * [sum_{?y : node} [LINK(?y, ?x) ^ on(?y)]]);
    any'(?x) = exists_{?y : node} [LINK(?y, ?x) ^ on(?y)];
    all'(?x) = forall_{?y : node} [LINK(?y, ?x) => on(?y)];
    full'(?x) = forall_{?y : node} [LINK(?y, ?x) ^ on(?y)];
    some'(?x) = exists_{?y : node} [~LINK(?y, ?x) | on(?y)];
    noisy'(?x) = exists_{?y : node} [LINK(?y, ?x) ^ Bernoulli(0.3)];
    weak'(?x) = Bernoulli(prod_{?y : node} [if (LINK(?y, ?x))
                                            then (if (on(?y)) then 0.9 else 0.6) else 1.0]);
    ahead'(?x) = exists_{?y : node} [NEXT(?x, ?y) ^ on(?y)];
    behind'(?x) = Bernoulli(0.2 + 0.5 * [sum_{?y : node} [NEXT(?y, ?x) ^ on(?y)]]);
    seen(?x) = if (on'(?x)) then Bernoulli(0.9) else Bernoulli(0.2);
  };
  reward = [sum_{?y : node} [SOURCE(?y) ^ on(?y)]]
         + [sum_{?y : node} [NEVER(?y) ^ on(?y)]]
         + [sum_{?y : node} [W(?y) * on(?y)]]
         + [sum_{?x : node} [prod_{?y : node} [LINK(?y, ?x) ^ on(?y)]]]
         + (if (exists_{?y : node} [SOURCE(?y) ^ ~on(?y)]) then -1 else 0)
         + (if (forall_{?y : node} [SOURCE(?y) => on(?y)]) then 2 else 0);
}
"""

INSTANCE = """non-fluents sparse_guard_nf {
  domain = sparse_guard;
  objects { node : {n1, n2, n3, n4, n5}; };
  non-fluents {
    LINK(n1, n1) = true; LINK(n2, n1) = true; LINK(n3, n1) = true; LINK(n4, n1) = true;
    LINK(n5, n1) = true; LINK(n1, n2) = true; LINK(n3, n2) = true; LINK(n2, n3) = true;
    LINK(n4, n5) = true;
    NEXT(n1, n2) = true; NEXT(n2, n3) = true; NEXT(n3, n4) = true; NEXT(n4, n5) = true;
    SOURCE(n2) = true; SOURCE(n5) = true;
    W(n3) = 0.5; W(n5) = -0.25;
  };
}
instance sparse_guard_inst {
  domain = sparse_guard;
  non-fluents = sparse_guard_nf;
  init-state { on(n1) = true; on(n3) = true; };
  max-nondef-actions = 1;
  horizon = 20;
  discount = 0.9;
}
"""


@pytest.fixture(scope="module")
def hand(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("sparse_guard")
    (d / "domain.rddl").write_text(DOMAIN)
    (d / "instance.rddl").write_text(INSTANCE)
    return d


def draw_for_draw(a, b, states: list[np.ndarray], n: int, seed: int) -> int:  # type: ignore[no-untyped-def]
    """Steps where two compiled models given the same state, action and stream differ."""
    ra, rb = seed_stream(seed), seed_stream(seed)
    oa, ob = a.new_state(), b.new_state()
    g = np.random.default_rng(seed)
    diff = 0
    for k in range(n):
        s = states[k % len(states)]
        act = int(g.integers(a.n_actions))
        if a.step(s, act, oa, ra) != b.step(s, act, ob, rb) or not np.array_equal(oa, ob):
            diff += 1
    return diff


def test_sparse_split_forms() -> None:
    """Which body shapes have a constant guard, and whether it filters or absorbs."""
    from rospomdp.io.rddl.corpus import problem

    cg = ExprEmitter(read_rddl(problem("sysadmin").folder, 1))
    G = Fluent("CONNECTED", (Var("?y"), Var("?x")))
    B = Fluent("running", (Var("?y"),))

    def ok(c: object) -> bool:
        return aggregates.is_const(cg, c, {"?x", "?y"})  # type: ignore[arg-type]

    v = (("?y", "computer"),)
    assert aggregates.sparse_split(cg, Agg("sum", v, and_(G, B)), ok) == (G, B, "filter")
    assert aggregates.sparse_split(cg, Agg("exists", v, and_(B, G)), ok) == (G, B, "filter")
    assert aggregates.sparse_split(cg, Agg("forall", v, Op("=>", (G, B))), ok) == (G, B, "filter")
    assert aggregates.sparse_split(cg, Agg("forall", v, and_(G, B)), ok) == (G, B, "absorb")
    assert aggregates.sparse_split(cg, Agg("prod", v, and_(G, B)), ok) == (G, B, "absorb")
    x = If(G, Const(0.5), Const(1.0))
    assert aggregates.sparse_split(cg, Agg("prod", v, x), ok) == (G, Const(0.5), "filter")
    assert aggregates.sparse_split(cg, Agg("prod", v, If(G, Const(0.5), Const(0.0))), ok) is None
    assert aggregates.sparse_split(cg, Agg("sum", v, B), ok) is None  # no constant part
    assert aggregates.sparse_split(cg, Agg("max", v, and_(G, B)), ok) is None


def test_hand_model_is_generated_sparse(hand: Path) -> None:
    """Every aggregate of the hand model takes a sparse path (CSR loop or unrolled list);
    the dense reference keeps the loops over all nodes."""
    m = read_rddl(hand)
    # the plain sampling form: the fast one adds a draw pass per Bernoulli CPF loop
    sparse, dense = generate(m, fast=False), generate(m, sparse=False, fast=False)
    step, dstep = sparse[sparse.index("def step") :], dense[dense.index("def step") :]
    # 2 schemas (flip, noop): every piece but the first CPF (flip writes it) is shared; of
    # that CPF's statements only flip's argument and its write of out[p0] are flip's own
    # (guarded ``if sch == 0``), its loop is emitted once for both
    assert step.count("sch == ") == 2
    # 8 aggregates with the outer ?x: CSR loops, 2 over NEXT: one index per row
    assert step.count("range(SPO_") == 1 + 7
    assert step.count("= SP1_") == 2
    assert "SPO_" not in dense and "SP1_" not in dense
    # left over all 5 nodes: the 9 CPF loops, the observation's and the reward's sum over ?x;
    # the 10 sparse aggregates and the 5 of the reward without outer variables (unrolled) are
    # gone
    assert step.count("in range(5)") == 1 + 10
    assert dstep.count("in range(5)") == 1 * 2 + (10 + 9 + 5)


@pytest.mark.slow
def test_hand_model_matches_dense_and_interpreter(hand: Path, cache_dir: Path) -> None:
    m = read_rddl(hand)
    sp = compile_model(m, cache_dir=cache_dir)
    de = compile_model(m, cache_dir=cache_dir, sparse=False)
    assert sp.path != de.path
    states = reachable_states(m, n_walks=10, depth=10, seed=4)
    assert len(states) >= 20
    assert draw_for_draw(sp, de, states, 4000, seed=2) == 0
    fails, n_tests = differential(sp, states[:3], pairs_per_state=2, n=1200, seed=21)
    assert n_tests > 30
    assert fails == []


def test_hand_model_matches_pyrddlgym(hand: Path) -> None:
    from tests.io.rddl.test_compiled_vs_pyrddlgym import compiled_vs_pyrddlgym

    assert compiled_vs_pyrddlgym(hand, None, n=600, n_actions=3, seed=5) == []


@pytest.mark.slow
@pytest.mark.parametrize("name,k", [("sysadmin", 10), ("traffic", 1), ("traffic", 10)])
def test_ippc_sparse_matches_dense_draw_for_draw(name: str, k: int, cache_dir: Path) -> None:
    from rospomdp.io.rddl.corpus import problem

    m = read_rddl(problem(name).folder, k)
    sp = compile_model(m, cache_dir=cache_dir)
    text = Path(sp.path).read_text()
    # a CSR loop, an index table, or (fast form, small bool fluents) a bit-mask count
    assert "range(SPO_" in text or "= SP1_" in text or "popcount(" in text
    de = compile_model(m, cache_dir=cache_dir, sparse=False)
    states = reachable_states(m, n_walks=4, depth=6, seed=5)
    assert draw_for_draw(sp, de, states, 3000, seed=3) == 0


@pytest.mark.slow
def test_traffic_sparse_matches_interpreter(cache_dir: Path) -> None:
    """Traffic's nested guarded quantifiers (flows into cells and intersections) against the
    interpreter (sysadmin's guarded sum: ``tests/compile/test_rddl.py``)."""
    from rospomdp.io.rddl.corpus import problem

    m = read_rddl(problem("traffic").folder, 1)
    sp = compile_model(m, cache_dir=cache_dir)
    states = reachable_states(m, n_walks=4, depth=6, seed=5)
    # most marginals are deterministic (one category, no test); the joint outcome and the
    # support check still see every next-state cell
    fails, n_tests = differential(sp, states[:2], pairs_per_state=1, n=400, seed=9)
    assert n_tests >= 4
    assert fails == []
