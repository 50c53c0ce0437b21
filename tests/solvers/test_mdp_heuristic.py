"""The mdp leaf value: exact values on deterministic toys, order independence, overflow
fallback, and the planner using it."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from rospomdp.belief import ParticleBelief
from rospomdp.compile.rng import seed_stream
from rospomdp.solvers import PomcpConfig, SolverConfig, make_planner
from rospomdp.solvers import pomcp_kernel as K
from rospomdp.solvers.mdp_heuristic import MDPHeuristic
from rospomdp.solvers.pomcp import Tree
from tests.solvers import pomdp_toys as T


def _heuristic(m, roots, horizon=6, max_states=64, seed=0):
    h = MDPHeuristic(m.state_size, horizon, max_states, 16, max_states * 128)
    tree = Tree(m.n_actions, 16, 64, 64)
    n = h.extend(m, np.asarray(roots, np.int64), m.discount, seed, tree.lc)
    return h, tree, n


def test_findcan_values_are_exact():
    m = T.findcan()
    h, _, n = _heuristic(m, [[1, 1, 0], [1, 2, 0]])
    # reachable: robot 0..2 x can 1..2, not holding (picking ends the episode)
    assert n == 6
    g, cost, goal = m.discount, T.FC_COST, T.FC_GOAL
    assert h.value(np.array([1, 1, 0]), 0) == 0.0
    assert h.value(np.array([1, 1, 0]), 1) == pytest.approx(goal - cost)  # pick now
    assert h.value(np.array([1, 2, 0]), 1) == pytest.approx(-cost)  # nothing pays at once
    assert h.value(np.array([1, 2, 0]), 2) == pytest.approx(-cost + g * (goal - cost))
    assert h.value(np.array([0, 2, 0]), 5) == pytest.approx(-cost + g * (goal - cost))
    assert h.value(np.array([2, 2, 1]), 3) is None  # never reached


def test_tiger_values_are_exact():
    m = T.tiger()
    h, _, n = _heuristic(m, [[0], [1]])
    assert n == 2
    for s in (0, 1):
        assert h.value(np.array([s]), 1) == 10.0 and h.value(np.array([s]), 5) == 10.0


def test_values_do_not_depend_on_discovery_order():
    """Each state's transitions are sampled from its own stream, so a table grown from other
    roots, in another order, gives the same value to every shared state (resume-safe)."""
    m = T.findcan()
    a, _, _ = _heuristic(m, [[1, 1, 0]])
    a.extend(m, np.array([[0, 2, 0]], np.int64), m.discount, 0, Tree(m.n_actions, 16, 64, 64).lc)
    b, _, _ = _heuristic(m, [[0, 2, 0], [2, 1, 0]])
    for s in ([1, 1, 0], [0, 2, 0], [2, 1, 0], [1, 2, 0]):
        for d in range(7):
            assert a.value(np.array(s), d) == b.value(np.array(s), d)


def test_overflow_switches_the_table_off(caplog):
    m = T.findcan()
    h, _, n = _heuristic(m, [[1, 1, 0], [1, 2, 0]], max_states=3)
    assert n == -1 and not h.ok
    b = ParticleBelief.from_initial(m, 100, seed_stream(1))
    cfg = SolverConfig(
        sims_per_move=3000, mdp_max_states=3, seed=1, pomcp=PomcpConfig(rollout="mdp")
    )
    p = make_planner("pomcp", m, cfg)
    with caplog.at_level(logging.WARNING, logger="rospomdp.solvers.pomcp"):
        a, info = p.plan(b)
    assert "random-legal rollouts instead" in caplog.text
    assert p.ip[K.I_LEAF] == 0 and info.simulations == 3000


def test_planner_with_mdp_leaves_senses_then_picks():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 300, seed_stream(2))
    p = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=20_000, seed=4, pomcp=PomcpConfig(rollout="mdp"))
    )
    a, info = p.plan(b)
    assert a == T.FC_SENSE and p.mdp is not None and p.mdp.n_states == 6
    certain = ParticleBelief(m, np.array([[1, 1, 0]] * 50))
    p.reset()
    a, info = p.plan(certain)
    assert a == T.FC_PICK and info.q[T.FC_PICK] == pytest.approx(T.FC_GOAL - T.FC_COST)


def test_mdp_planner_is_deterministic():
    m = T.findcan()
    out = []
    for _ in range(2):
        b = ParticleBelief.from_initial(m, 100, seed_stream(3))
        p = make_planner(
            "pomcp", m, SolverConfig(sims_per_move=4000, seed=9, pomcp=PomcpConfig(rollout="mdp"))
        )
        a, info = p.plan(b)
        out.append((a, repr(info.q.tolist()), info.n.tolist(), info.tree_nodes))
    assert out[0] == out[1]
