"""Bounds derived from the model: the additive abstraction is an upper bound of the exact MDP
value, the Rmax bound is proven, the repeated-action policy value is a lower bound and is
what it says, and DESPOT with them is deterministic."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from rospomdp.belief import ParticleBelief
from rospomdp.compile import compile_model
from rospomdp.compile.rng import seed_stream
from rospomdp.io.rddl import read_rddl
from rospomdp.solvers import DespotConfig, SolverConfig, make_planner
from rospomdp.solvers import abstraction as A
from rospomdp.solvers import despot_kernel as D
from rospomdp.solvers.mdp_heuristic import MDPHeuristic
from rospomdp.solvers.tables import M_STATES, M_TRANS, abstract_value, legal_cache
from tests.solvers import pomdp_toys as T

ROOT = Path(__file__).resolve().parents[2]
RS78 = ROOT / "benchmarks" / "domains" / "rocksample_7_8"
DEPTH = 30


@pytest.fixture(scope="module")
def rs78():
    return compile_model(read_rddl(RS78))


def _all_rock_states(m) -> np.ndarray:
    """The start cell with every one of the 2^8 rock qualities."""
    s = np.empty(m.state_size, np.int64)
    m.init(s, seed_stream(5))
    idx = m.model.grounding.state.index
    good = [idx[("good", (r,))] for r in range(8)]
    out = []
    for bits in itertools.product((0, 1), repeat=8):
        t = s.copy()
        t[good] = bits
        out.append(t)
    return np.array(out)


@pytest.fixture(scope="module")
def rs78_table(rs78):
    """The exact MDP table of RockSample(7,8) (moves and samples are deterministic, so the
    sampled transitions are the exact ones) over every state reachable from the start."""
    h = MDPHeuristic(rs78.state_size, DEPTH, 1 << 15, 2, 1 << 22)
    lc = legal_cache(rs78.n_actions, 1 << 12)
    assert h.extend(rs78, _all_rock_states(rs78), rs78.discount, 1, lc) > 0
    return h


@pytest.mark.parametrize("max_states", [98 * 4, 98 * 16, 98 * 256])
def test_abstraction_bounds_the_exact_value_from_above(rs78, rs78_table, max_states):
    """For every state of the exact table and every horizon, the abstraction's value is at
    least the exact optimal value; with one component holding every rock it is the value."""
    ab = A.build(rs78, _all_rock_states(rs78)[0], DEPTH, max_states, 2, 0, decompositions=2)
    assert ab.table.mc[0] > 0, ab.reason
    assert all(n <= max_states for sizes in ab.sizes for n in sizes)
    tab = rs78_table.table
    n = int(tab.mc[M_STATES])
    gap = []
    for k in range(n):
        s = tab.states[k]
        for h in (1, 5, 12, DEPTH):
            u = abstract_value(ab.table, s, h)
            v = tab.vtab[k, h]
            assert u >= v - 1e-9, (k, h, u, v)
            gap.append(u - v)
    if max_states >= 98 * 256:  # the whole state in one component: exact
        assert max(gap) == pytest.approx(0.0, abs=1e-9)
    else:
        assert max(gap) > 0.0  # a real abstraction: it does lose something


def test_two_decompositions_combine_by_min(rs78):
    s0 = _all_rock_states(rs78)[255]
    one = A.build(rs78, s0, DEPTH, 98 * 4, 2, 0, decompositions=1)
    two = A.build(rs78, s0, DEPTH, 98 * 4, 2, 0, decompositions=3)
    assert int(two.table.mc[1]) >= 2
    for s in _all_rock_states(rs78)[::17]:
        assert abstract_value(two.table, s, DEPTH) <= abstract_value(one.table, s, DEPTH) + 1e-12


def test_rmax_is_the_largest_one_step_reward(rs78, rs78_table):
    """RockSample's best one-step reward is 10 (a good rock or the exit); the terms' joint
    maximum over the shared position finds it, not 10 per rock."""
    ab = A.build(rs78, _all_rock_states(rs78)[0], DEPTH, 98 * 4, 2, 0)
    tab = rs78_table.table
    seen = float(tab.tr[: int(tab.mc[M_TRANS])].max())
    assert ab.rmax == pytest.approx(10.0)
    assert ab.rmax >= seen


def test_a_model_without_expressions_gets_no_abstraction():
    m = T.tiger(horizon=3)
    ab = A.build(m, np.zeros(m.state_size, np.int64), 3, 1 << 10, 2, 0)
    assert ab.table.mc[0] == 0 and ab.rmax is None and ab.reason


def _repeat_python(m, ids, states, d0, dmax, seed) -> float:
    """The same policy value computed step by step in Python, to the depth (no shortcut)."""
    rng = np.zeros(1, np.uint64)
    out = np.empty(m.state_size, np.int64)
    best = -np.inf
    acts = sorted({a for s in states for a in range(m.n_actions) if m.legal(s, a)})
    for a in acts:
        g = 0.0
        for i, s0 in zip(ids, states, strict=True):
            s = s0.copy()
            disc = 1.0
            for d in range(d0, dmax):
                D.scenario_stream(rng, seed, i, d)
                _o, r, done = m.step(s, a, out, rng)
                g += disc * r
                if done:
                    break
                s = out.copy()
                disc *= m.discount
        best = max(best, g / len(ids))
    return best


@pytest.mark.parametrize("model", ["rs78", "tiger"])
def test_repeated_action_value_is_the_policy_value(rs78, model):
    """The kernel's repeated-action value (with its fixed-point shortcut) equals the same
    policy simulated to the depth, and is at most the best policy value on the scenarios."""
    m = rs78 if model == "rs78" else T.tiger(horizon=6)
    states = (
        _all_rock_states(rs78)[::9] if model == "rs78" else np.array([[i % 2] for i in range(40)])
    )
    states = np.ascontiguousarray(states, np.int64)
    n = len(states)
    ids = np.arange(n, dtype=np.int64)
    seed = np.uint64(77)
    dmax = 25 if model == "rs78" else 6
    ip = np.zeros(D.N_IP, np.int64)
    ip[D.I_NACT] = m.n_actions
    ip[D.I_DEPTH] = dmax
    fp = np.zeros(D.N_FP, np.float64)
    fp[D.F_GAMMA] = m.discount
    lc = legal_cache(m.n_actions, 1 << 10)
    cnt = np.zeros(D.N_CNT, np.int64)
    got = D._repeat_value(
        m.step, m.legal, ids, states, n, 0, seed, fp, ip, lc,
        np.empty(m.state_size, np.int64), np.empty(m.state_size, np.int64),
        np.empty(m.n_actions), np.zeros(1, np.uint64), cnt,
    )  # fmt: skip
    assert got == pytest.approx(_repeat_python(m, ids, states, 0, dmax, seed), abs=1e-9)


def test_despot_without_a_table_uses_the_abstraction_and_repeats_its_decisions(rs78):
    """MDP table off (too small): the abstraction gives the upper bound (tighter than Rmax,
    above the exact value), and the same seed gives the same decisions."""
    cfg = SolverConfig(
        seed=4, mdp_max_states=64, despot=DespotConfig(scenarios=100, abstraction_states=98 * 16)
    )
    b = ParticleBelief.from_initial(rs78, 200, np.array([9], np.uint64))
    runs = []
    for _ in range(2):
        p = make_planner("despot", rs78, cfg)
        acts = []
        for _ in range(2):
            a, info = p.plan(b, 30)
            acts.append((a, info.simulations, info.tree_nodes, tuple(np.nan_to_num(info.q))))
        runs.append(acts)
        assert p.bounds.abstraction is not None and p.bounds.abstraction.table.mc[0] > 0
        assert p.bounds.rmax_proven and p.bounds.rmax == pytest.approx(10.0)
        lo, up = p.root_bounds()
        rmax_bound = 10.0 * (1 - rs78.discount**p.depth) / (1 - rs78.discount)
        assert lo <= up < rmax_bound
    assert runs[0] == runs[1]
