"""The fast sampling form of generated code (``generate(fast=True)``, the default): counter-based
draws (two 32-bit Bernoulli draws per SplitMix64 output), two-pass Bernoulli writes, bit-mask
counts, selects, reciprocal tables, fastmath. Its stream helpers must give the specified
numbers of the sequential stream and be uniform (chi-square, fixed seeds); its steps must equal
the plain form's (draws in place, branches, loops) step for step from the same seed (floats up
to reassociation and reciprocals)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from numba import njit
from scipy.stats import binomtest, chi2_contingency, chisquare

from rospomdp.compile import compile_model
from rospomdp.compile.codegen import generate
from rospomdp.compile.codegen.emit import Ctx
from rospomdp.compile.codegen.expr import ExprEmitter, speculable
from rospomdp.compile.rng import bern_threshold32, next_u64, out_at, seed_stream, skip, u32_at
from rospomdp.io.rddl import read_rddl
from rospomdp.io.rddl.corpus import problem
from rospomdp.model.expr import Agg, Bernoulli, Const, Fluent, Op, Var, and_
from tests.compile.harness import reachable_states
from tests.compile.test_sparse import DOMAIN, INSTANCE

TWO32 = 2**32


@njit(cache=True)
def _u32_run(x, n):  # pragma: no cover - compiled
    out = np.empty(n, np.int64)
    for j in range(n):
        out[j] = u32_at(x, j, n // 2)
    return out


@njit(cache=True)
def _bern_count(x, n, p):  # pragma: no cover - compiled
    t = bern_threshold32(p)
    c = 0
    for j in range(n):
        c += u32_at(x, j, n // 2) < t
    return c


def test_counter_outputs_are_the_sequential_stream() -> None:
    st = seed_stream(123)
    x = np.uint64(st[0])
    seq = [int(next_u64(st)) for _ in range(500)]
    assert [int(out_at(x, k)) for k in range(500)] == seq
    assert skip(x, 500) == st[0]  # the state n sequential draws leave


@pytest.mark.parametrize("n", [1, 2, 5, 50])
def test_u32_blocks_are_the_halves_of_the_sequential_outputs(n: int) -> None:
    st = seed_stream(99, n)
    x = np.uint64(st[0])
    outs = [int(next_u64(st)) for _ in range((n + 1) // 2)]
    m = n // 2
    want = (
        [o >> 32 for o in outs[:m]]
        + [o & 0xFFFFFFFF for o in outs[:m]]
        + ([outs[m] >> 32] if n % 2 else [])
    )
    assert [u32_at(x, j, m) for j in range(n)] == want
    assert skip(x, (n + 1) // 2) == st[0]


@pytest.mark.parametrize("n", [160_000, 160_001])
def test_u32_uniform_and_serially_independent(n: int) -> None:
    u = _u32_run(np.uint64(seed_stream(7)[0]), n)
    assert u.min() >= 0 and u.max() < TWO32
    for bins in (u >> 28, u & 15, (u >> 14) & 15):  # high, low and middle bits
        assert chisquare(np.bincount(bins, minlength=16)).pvalue > 1e-3
    for a, b in ((u[:-1], u[1:]), (u[: n // 2], u[n // 2 : 2 * (n // 2)])):
        # successive draws, and the two halves of one output: 4 x 4 contingency
        table = np.zeros((4, 4), np.int64)
        np.add.at(table, (a >> 30, b >> 30), 1)
        assert chi2_contingency(table)[1] > 1e-3


@pytest.mark.parametrize("p", [0.002, 0.05, 0.3, 0.5, 0.95])
def test_bernoulli_threshold_frequency(p: float) -> None:
    n = 100_000
    c = _bern_count(np.uint64(seed_stream(11, int(p * 1000))[0]), n, p)
    assert binomtest(int(c), n, p).pvalue > 1e-3


def test_bernoulli_threshold_edges() -> None:
    assert bern_threshold32(0.0) == 0
    assert bern_threshold32(1.0) == TWO32  # above every 32-bit draw: always
    assert bern_threshold32(0.5) == TWO32 // 2
    assert bern_threshold32(1.5) >= TWO32 and bern_threshold32(1e300) >= TWO32
    assert bern_threshold32(-0.5) <= 0 and bern_threshold32(-1e300) <= 0
    assert bern_threshold32(math.nan) == 0  # u < nan is false: never
    # 32-bit resolution: P(u32 < t) = t / 2**32 is within 2**-32 below p
    for p in (0.1, 0.123456789, 0.95):
        assert 0 <= p - bern_threshold32(p) / TWO32 < 2.0**-32


def _hand(tmp: Path) -> Path:
    (tmp / "domain.rddl").write_text(DOMAIN)
    (tmp / "instance.rddl").write_text(INSTANCE)
    return tmp


def _models(tmp: Path):  # type: ignore[no-untyped-def]
    return [
        ("sysadmin:10", read_rddl(problem("sysadmin").folder, 10)),
        ("sysadmin:1", read_rddl(problem("sysadmin").folder, 1)),
        ("hand", read_rddl(_hand(tmp))),
    ]


def test_fast_form_uses_the_fast_paths(tmp_path: Path) -> None:
    """Guards the step-for-step test below against comparing two plain forms."""
    for name, m in _models(tmp_path):
        fast, plain = generate(m), generate(m, fast=False)
        step = fast[fast.index("def step") : fast.index("def init")]
        pstep = plain[plain.index("def step") : plain.index("def init")]
        assert "fastmath" in fast and "fastmath" not in plain
        for token in ("out_at(", "hi32(", "lo32(", "popcount(", "select("):
            assert token in step, (name, token)
            assert token not in pstep, (name, token)
        assert "u32_at(" in pstep and "u32_at(" not in step, name
        assert "bern_threshold32(" in step and "bern_threshold32(" in pstep, name
        if name.startswith("sysadmin"):  # every draw counter-based, no data-dependent loop
            assert "rand01(rng)" not in step and "range(SPO_" not in step, name
            # running ? f(neighbours) : p is a select; 1 / (1 + degree) a reciprocal table
            assert "select((s[" in step and "RCP_" in step and " / " not in step, name
            assert " if " in pstep and " / " in pstep, name


def test_speculable_arms() -> None:
    """Which ``if`` arms ``select`` may compute where their condition is false."""
    x = Var("?x")
    run = Fluent("running", (x,))
    assert speculable(Op("+", (Const(0.45), Op("*", (Const(0.5), run)))), "(0.45 + (0.5 * a))")
    assert not speculable(Op("/", (Const(1.0), run)), "(1.0 / a)")  # may divide by zero
    # a division generated as a reciprocal table lookup cannot fail
    assert speculable(Op("/", (run, Fluent("DEGREE", (x,)))), "(a * RCP_0[i1])")
    assert not speculable(Op("mod", (Const(3), run)), "(3 % a)")
    assert not speculable(Op("ln", (run,)), "math.log(a)")
    assert not speculable(Bernoulli(Const(0.5)), "t1")  # a draw
    assert not speculable(Fluent("running", (Op("+", (x, Const(1))),)), "s[i1 + 1]")
    assert not speculable(Const(1.0), "x" * 200)  # too long to be worth computing always


def test_reciprocal_table_only_when_never_zero() -> None:
    m = read_rddl(problem("sysadmin").folder, 1)
    cg = ExprEmitter(m)
    ctx = Ctx({"?x": "i1"}, {"?x": "computer"})
    y = Var("?y")
    degree = Agg("sum", (("?y", "computer"),), Fluent("CONNECTED", (y, Var("?x"))))
    assert cg.reciprocal(Op("+", (Const(1), degree)), ctx) == "RCP_0[i1]"
    with_zero = Agg(
        "sum",
        (("?y", "computer"),),
        and_(Fluent("CONNECTED", (y, Var("?x"))), Op("==", (y, Var("?x")))),
    )
    assert cg.reciprocal(with_zero, ctx) is None  # nobody is connected to itself: 1 / 0
    assert cg.reciprocal(Fluent("running", (Var("?x"),)), ctx) is None  # state: not constant


def test_fast_equals_plain_step_for_step(tmp_path: Path, cache_dir: Path) -> None:
    for name, m in _models(tmp_path):
        fast = compile_model(m, cache_dir=cache_dir)
        plain = compile_model(m, cache_dir=cache_dir, fast=False)
        assert fast.path != plain.path
        states = reachable_states(m, n_walks=8, depth=12, seed=3)
        rf, rp = seed_stream(5), seed_stream(5)
        of, op = fast.new_state(), plain.new_state()
        g = np.random.default_rng(1)
        for k in range(3000):
            s = states[k % len(states)]
            a = int(g.integers(fast.n_actions))
            obs_f, r_f, d_f = fast.step(s, a, of, rf)
            obs_p, r_p, d_p = plain.step(s, a, op, rp)
            assert (obs_f, d_f) == (obs_p, d_p), (name, k)
            assert np.array_equal(of, op), (name, k)
            assert math.isclose(r_f, r_p, rel_tol=1e-12, abs_tol=1e-12), (name, k)
            assert rf[0] == rp[0], (name, k)  # the same number of draws taken
