"""POMCP: values against exact ones, backups, legal-union candidates, determinism, tree reuse,
budgets, fallback, the random-legal rollout sampler, config errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from rospomdp.belief import ParticleBelief
from rospomdp.compile.rng import seed_stream
from rospomdp.solvers import (
    POMCP,
    Budget,
    PlanningError,
    PomcpConfig,
    SolverConfig,
    SolverConfigError,
    available_planners,
    make_planner,
)
from rospomdp.solvers import pomcp_kernel as K
from rospomdp.solvers.tables import NO_TABLE
from tests.solvers import pomdp_toys as T

LISTEN, OPEN_LEFT, OPEN_RIGHT = 0, 1, 2
SENSE, PICK = T.FC_SENSE, T.FC_PICK


def tiger_belief(p_right: float = 0.5, n: int = 1000) -> ParticleBelief:
    k = round(n * p_right)
    return ParticleBelief(T.tiger(), np.array([[1]] * k + [[0]] * (n - k), np.int64))


def test_registry():
    assert "pomcp" in available_planners()
    assert isinstance(make_planner("pomcp", T.tiger()), POMCP)
    with pytest.raises(SolverConfigError, match="did you mean 'pomcp'"):
        make_planner("pomcpp", T.tiger())


@pytest.mark.parametrize("rollout", ["random-legal", "mdp"])
def test_tiger_listens_and_root_value_is_close_to_exact(rollout):
    m = T.tiger(horizon=4)
    exact = T.tiger_exact_q(0.5, 4, m.discount)
    assert exact.argmax() == LISTEN
    cfg = SolverConfig(sims_per_move=200_000, seed=1, pomcp=PomcpConfig(rollout=rollout, **T.PLAIN))
    p = make_planner("pomcp", m, cfg)
    a, info = p.plan(tiger_belief())
    assert a == LISTEN and info.action_name == "listen"
    assert info.simulations == 200_000 and info.n.sum() == 200_000
    assert abs(info.q[LISTEN] - exact[LISTEN]) < 1.0
    assert info.max_depth == 4
    assert info.ucb_c == pytest.approx(110.0)  # scale-aware: max reward 10 - min reward -100


def test_backups_are_exact_on_one_step():
    """Horizon 1, three sims: each root action once (untried first) with its exact reward."""
    m = T.tiger(horizon=1)
    p = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=3, seed=0, pomcp=PomcpConfig(**T.PLAIN))
    )
    a, info = p.plan(tiger_belief(1.0, 10))  # tiger surely right
    assert list(info.n) == [1, 1, 1]
    assert info.q.tolist() == [-1.0, 10.0, -100.0]
    assert a == OPEN_LEFT


def test_backups_discount_a_two_step_path():
    """Horizon 2 with c = 0: after the three untried actions, every sim listens then the
    leaf below the listen node is worth the best immediate reward; check the running mean."""
    m = T.tiger(horizon=2, discount=0.5)
    p = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=2000, seed=0, pomcp=PomcpConfig(ucb_c=0.0))
    )
    a, info = p.plan(tiger_belief(1.0, 10))
    assert a == OPEN_LEFT and info.q[OPEN_LEFT] == 10.0 and info.q[OPEN_RIGHT] == -100.0
    # listen: -1 + 0.5 * (reward of the next step, one of 10, -100, -1) averaged over its visits
    q_listen = info.q[LISTEN]
    assert -1 + 0.5 * -100 <= q_listen <= -1 + 0.5 * 10


def test_findcan_senses_before_picking_with_legal_union():
    """pick is legal only where the can is (hidden): a planner that only tries actions legal
    in the simulated state never pays the -1000 and picks blindly; the union prices it."""
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 400, seed_stream(3))
    cfg = SolverConfig(sims_per_move=30_000, seed=2)
    a, info = make_planner("pomcp", m, cfg).plan(b)
    assert a == SENSE
    assert info.n[PICK] > 0 and info.q[PICK] < info.q[SENSE]
    naive = SolverConfig(sims_per_move=30_000, seed=2, pomcp=PomcpConfig(candidates="state"))
    a2, info2 = make_planner("pomcp", m, naive).plan(b)
    assert a2 == PICK  # the documented failure the union fixes
    a3, _ = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=30_000, pomcp=PomcpConfig(candidates="all"))
    ).plan(b)
    assert a3 == SENSE


@pytest.mark.parametrize("can", [1, 2])
def test_findcan_episode_reaches_goal(can):
    """Plan, act in a world with the can at ``can``, update belief and tree, repeat."""
    m = T.findcan()
    rng = seed_stream(10 + can)
    b = ParticleBelief.from_initial(m, 200, rng)
    p = make_planner("pomcp", m, SolverConfig(sims_per_move=20_000, seed=can))
    s = np.array([1, can, 0], np.int64)
    s2 = np.empty(3, np.int64)
    world_rng = seed_stream(99)
    actions = []
    for _ in range(m.horizon):
        a, _ = p.plan(b)
        obs, r, done = m.step(s, a, s2, world_rng)
        actions.append(a)
        assert obs != -1, f"planner took an invalid action: {actions}"
        s[:] = s2
        if done:
            break
        p.update(a, obs)
        b.update(a, obs, rng)
    assert done and s[2] == 1
    assert actions.index(SENSE) < actions.index(PICK)


def _plan_record(cfg: SolverConfig) -> tuple:
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(1))
    p = make_planner("pomcp", m, cfg)
    a, info = p.plan(b)
    p.update(a, 1)
    a2, info2 = p.plan(b)
    return (
        a,
        repr(info.q.tolist()),
        info.n.tolist(),
        info.simulations,
        info.tree_nodes,
        info.max_depth,
        a2,
        repr(info2.q.tolist()),
        info2.n.tolist(),
        info2.tree_nodes,
    )


def test_same_seed_same_decision_and_info():
    cfg = SolverConfig(sims_per_move=5000, seed=123)
    r1, r2 = _plan_record(cfg), _plan_record(cfg)
    assert r1 == r2
    r3 = _plan_record(SolverConfig(sims_per_move=5000, seed=124))
    assert r3[1:3] != r1[1:3]


def test_batching_does_not_change_the_search():
    """The kernel keeps all state in arrays: 3000 sims in one call or in batches agree."""
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(1))
    cfg = SolverConfig(sims_per_move=3000, seed=5, pomcp=PomcpConfig(rollout="random-legal"))
    a = make_planner("pomcp", m, cfg)
    b_ = make_planner("pomcp", m, cfg)
    info_a = a.plan(b, 3000)[1]  # batches 64, 256, 1024, rest
    t = b_.tree
    b_.ip[K.I_MAXDEPTH] = b_.depth
    b_.ip[K.I_MERGE] = 1
    K.search(m.step, m.legal, b.particles, 3000, t.arrays, t.lc, NO_TABLE, b_.fp, b_.ip, b_.rng)
    kids = b_.root_children()
    assert {k: v for k, v in a.root_children().items()} == kids
    assert info_a.tree_nodes == t.n_nodes


def _dump(p: POMCP, node: int) -> dict:
    """Canonical nested form of the subtree under ``node``: {action: (n, q, {obs: child})}."""
    t = p.tree
    by_edge: dict[int, list[tuple[int, int]]] = {}
    for e, o, c in t.ht[t.ht[:, 0] >= 0].tolist():
        by_edge.setdefault(e, []).append((o, c))

    def rec(n: int) -> dict:
        out = {}
        e = int(t.nd[n, 1])
        while e != -1:
            kids = {o: rec(c) for o, c in sorted(by_edge.get(e, []))}
            out[int(t.ed[e, 1])] = (int(t.ed[e, 3]), float(t.eq[e]), kids)
            e = int(t.ed[e, 2])
        return {"n": int(t.nd[n, 0]), "edges": out}

    return rec(node)


def test_tree_reuse_keeps_the_subtree_stats():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(4))
    p = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=4000, seed=3, pomcp=PomcpConfig(max_nodes=8192))
    )
    a, info = p.plan(b)
    assert a == SENSE and not info.reused
    child = int(K.find_child(p.tree.nd, p.tree.ed, p.tree.ht, p.tree.root, SENSE, 1))
    assert child > 0
    before = _dump(p, child)
    nodes_before = p.tree.n_nodes
    assert p.update(SENSE, 1) is True
    assert p.tree.root == 0 and p.tree.n_nodes < nodes_before
    assert _dump(p, 0) == before
    b.update(SENSE, 1, seed_stream(5))
    _, info2 = p.plan(b)
    assert info2.reused and info2.n.sum() == before["n"] + 4000
    # an (action, obs) pair the tree never saw: start afresh
    assert p.update(0, 7) is False and p.tree.n_nodes == 0 and p.tree.root == -1


def test_no_reuse_when_disabled():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(4))
    p = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=2000, pomcp=PomcpConfig(reuse_tree=False))
    )
    a, _ = p.plan(b)
    assert p.update(a, 1) is False and p.tree.root == -1


def test_full_tree_keeps_searching():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(4))
    p = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=5000, pomcp=PomcpConfig(max_nodes=16, max_edges=16))
    )
    a, info = p.plan(b)
    assert info.simulations == 5000 and info.tree_nodes <= 16 and info.tree_edges <= 16
    assert a in (SENSE, 0, 2)  # a legal, sensible action; never a blind pick


def test_time_budget():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(4))
    p = make_planner("pomcp", m, SolverConfig(time_per_move=0.05))
    _, info = p.plan(b)
    assert info.simulations > 100 and 0.05 <= info.wall_time < 1.0
    _, info = p.plan(b, Budget(sims=500, seconds=30.0))  # sims reached first
    assert info.simulations == 500


def test_depth_override_and_random_rollout():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(4))
    p = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=3000, pomcp=PomcpConfig(rollout="random"))
    )
    _, info = p.plan(b, depth=2)
    assert info.max_depth <= 2


def test_fallback():
    m = T.stuck()
    b = ParticleBelief(m, np.zeros((5, 1), np.int64))
    with pytest.raises(PlanningError, match="fallback"):
        make_planner("pomcp", m, SolverConfig(sims_per_move=100)).plan(b)
    a, info = make_planner("pomcp", m, SolverConfig(sims_per_move=100, fallback="wait")).plan(b)
    assert a == 1 and info.fallback
    with pytest.raises(SolverConfigError, match="did you mean 'wait'"):
        make_planner("pomcp", m, SolverConfig(fallback="wiat"))


def test_config_errors():
    with pytest.raises(SolverConfigError, match="did you mean 'random-legal'"):
        SolverConfig(pomcp=PomcpConfig(rollout="random_legal"))
    with pytest.raises(SolverConfigError, match="candidates"):
        SolverConfig(pomcp=PomcpConfig(candidates="unoin"))
    with pytest.raises(SolverConfigError, match="ucb_c"):
        SolverConfig(pomcp=PomcpConfig(ucb_c=-1.0))
    with pytest.raises(SolverConfigError, match="power of two"):
        SolverConfig(legal_cache=1000)
    with pytest.raises(SolverConfigError, match="budget"):
        Budget()
    p = make_planner("pomcp", T.findcan(), SolverConfig(sims_per_move=10))
    with pytest.raises(SolverConfigError, match=r"\(n, 3\)"):
        p.plan(np.zeros((4, 2), np.int64))


@pytest.mark.parametrize("tries", [0, 2, 50])
@pytest.mark.parametrize("state", [0, 1])
def test_random_legal_rollout_policy_is_uniform_over_legal_actions(tries, state):
    """chi-square of the real rollout code's first action against uniform on the legal set,
    whether the draw comes from rejection or from the cached enumeration."""
    t = POMCP(
        T.tiger(), SolverConfig(pomcp=PomcpConfig(max_nodes=16))
    ).tree  # a fresh legal-action cache
    n_act = 8
    s0 = np.array([state, -1], np.int64)
    legal = [a for a in range(n_act) if T.sparse_legal(s0, a)]
    out = np.empty((40_000, 2), np.int64)
    K.rollout_successors(
        T.sparse_step,
        T.sparse_legal,
        s0,
        n_act,
        1,
        tries,
        seed_stream(tries * 10 + state),
        t.lc,
        out,
        np.empty(len(out)),
    )
    counts = np.bincount(out[:, 1], minlength=n_act)
    assert set(np.flatnonzero(counts)) == set(legal)
    assert stats.chisquare(counts[legal]).pvalue > 1e-3


def test_random_rollout_policy_is_uniform_over_all_actions():
    t = POMCP(T.tiger(), SolverConfig(pomcp=PomcpConfig(max_nodes=16))).tree
    out = np.empty((40_000, 2), np.int64)
    K.rollout_successors(
        T.sparse_step,
        T.sparse_legal,
        np.array([0, -1], np.int64),
        8,
        0,
        0,
        seed_stream(1),
        t.lc,
        out,
        np.empty(len(out)),
    )
    counts = np.bincount(out[:, 1], minlength=8)
    assert stats.chisquare(counts).pvalue > 1e-3
