"""The MDP table's merged transitions and Q values, the tree priors built on them, and the
rollout's no-op redraws."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy import stats

from rospomdp.belief import ParticleBelief
from rospomdp.compile.api import INIT_SIG, LEGAL_SIG, STEP_SIG
from rospomdp.compile.rng import rand01, seed_stream
from rospomdp.solvers import PomcpConfig, SolverConfig, make_planner
from rospomdp.solvers import pomcp_kernel as K
from rospomdp.solvers.mdp_heuristic import MDPHeuristic
from rospomdp.solvers.pomcp import POMCP, Tree
from tests.solvers import pomdp_toys as T


def _table(m, roots, horizon=6, max_states=64, samples=16, seed=0):
    h = MDPHeuristic(m.state_size, horizon, max_states, samples, max_states * 128)
    n = h.extend(m, np.asarray(roots, np.int64), m.discount, seed, Tree(m.n_actions, 16, 64, 64).lc)
    return h, n


def test_deterministic_outcomes_are_merged_into_one_transition():
    """findcan's moves and pick are deterministic and sensing keeps the state: every legal
    action of every state is one transition of weight 1."""
    m = T.findcan()
    h, n = _table(m, [[1, 1, 0], [1, 2, 0]])
    for i in range(n):
        s = h.table.states[i]
        legal = [a for a in range(m.n_actions) if m.legal(s, a)]
        lo, k = int(h.table.st_off[i]), int(h.table.st_nt[i])
        assert list(h.table.ta[lo : lo + k]) == legal
        assert np.allclose(h.table.tw[lo : lo + k], 1.0)


def test_q_values_are_exact():
    m = T.findcan()
    h, _ = _table(m, [[1, 1, 0], [1, 2, 0]])
    g, cost, goal = m.discount, T.FC_COST, T.FC_GOAL
    assert h.q(np.array([1, 1, 0]), T.FC_PICK, 1) == pytest.approx(goal - cost)
    assert h.q(np.array([1, 1, 0]), T.FC_SENSE, 2) == pytest.approx(-cost + g * (goal - cost))
    # move 1 -> 2 with the can at 2, then pick: two steps
    assert h.q(np.array([1, 2, 0]), 2, 2) == pytest.approx(-cost + g * (goal - cost))
    assert h.q(np.array([1, 2, 0]), 2, 1) == pytest.approx(-cost)  # no time left to pick
    assert np.isnan(h.q(np.array([1, 2, 0]), T.FC_PICK, 3))  # not legal there
    assert h.q(np.array([2, 2, 1]), 0, 3) is None  # never reached
    for d in range(1, 7):  # V is the max over the legal actions' Q
        s = np.array([0, 2, 0])
        qs = [h.q(s, a, d) for a in range(m.n_actions) if m.legal(s, a)]
        assert h.value(s, d) == pytest.approx(max(qs))


# ---- a coin that lands heads with p 0.3 (stochastic next state) ------------------------------
P_HEADS = 0.3


@njit(LEGAL_SIG, cache=True)
def _coin_legal(s, a):  # pragma: no cover - compiled
    return s[0] == 0


@njit(STEP_SIG, cache=True)
def _coin_step(s, a, out, rng):  # pragma: no cover - compiled
    out[0] = 1 if rand01(rng) < P_HEADS else 2
    return 0, 1.0 if out[0] == 1 else 0.0, False


@njit(INIT_SIG, cache=True)
def _coin_init(out, rng):  # pragma: no cover - compiled
    out[0] = 0


def test_merged_weights_keep_the_outcome_frequencies():
    """Two outcomes from 4000 draws: two transitions whose weights sum to 1 and match
    p = 0.3 (binomial test)."""
    m = T.Toy("coin", _coin_step, _coin_legal, _coin_init, 1, 1, 0.9, 3, ("toss",))
    h, n = _table(m, [[0]], samples=4000)
    assert n == 3
    lo, k = int(h.table.st_off[0]), int(h.table.st_nt[0])
    assert k == 2 and h.table.tw[lo : lo + k].sum() == pytest.approx(1.0)
    heads = float(h.table.tw[lo : lo + k][h.table.tr[lo : lo + k] == 1.0][0])
    assert stats.binomtest(round(heads * 4000), 4000, P_HEADS).pvalue > 1e-3
    assert h.q(np.array([0]), 0, 1) == pytest.approx(heads)


def test_root_priors_are_the_particles_mean_q():
    """After one simulation every root edge holds prior_visits visits at the particles'
    mean table Q, except the simulated one, which has one more."""
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 50, seed_stream(3))
    cfg = SolverConfig(sims_per_move=1, seed=2, pomcp=PomcpConfig(prior_visits=7))
    p = make_planner("pomcp", m, cfg)
    p.plan(b)
    kids = p.root_children()
    assert sorted(n for n, _ in kids.values())[:-1] == [7] * (len(kids) - 1)
    assert max(n for n, _ in kids.values()) == 8
    for a, (n, q) in kids.items():
        if n == 7:
            qs = [p.mdp.q(s, a, p.depth) for s in b.particles]
            qs = [x for x in qs if not np.isnan(x)]
            assert q == pytest.approx(np.mean(qs))


# ---- a corridor with a -100 trap at every cell ------------------------------------------
@njit(LEGAL_SIG, cache=True)
def _trap_legal(s, a):  # pragma: no cover - compiled
    return True


@njit(STEP_SIG, cache=True)
def _trap_step(s, a, out, rng):  # pragma: no cover - compiled
    out[0] = s[0]
    if a == 0:  # advance; the fifth cell pays 10 and ends
        out[0] = s[0] + 1
        return 0, 10.0 if out[0] == 5 else 0.0, out[0] == 5
    if a == 1:  # the trap: stay, -100
        return 0, -100.0, False
    return 0, 1.0, True  # quit now with 1


@njit(INIT_SIG, cache=True)
def _trap_init(out, rng):  # pragma: no cover - compiled
    out[0] = 0


def _corridor():
    return T.Toy("corridor", _trap_step, _trap_legal, _trap_init, 3, 1, 0.95, 10,
                 ("advance", "trap", "quit"))  # fmt: skip


def test_priors_keep_the_search_off_a_priced_trap():
    """With priors the -100 action is never simulated at the root and the planner advances;
    without them every node tries it once first (here the polluted means even make the
    seeded search quit early)."""
    m = _corridor()
    b = ParticleBelief(m, np.zeros((10, 1), np.int64))
    base = dict(sims_per_move=3000, seed=1)
    with_p = make_planner(
        "pomcp", m, SolverConfig(**base, pomcp=PomcpConfig(prior_visits=10, ucb_c_mode="value"))
    )
    a, _ = with_p.plan(b)
    assert a == 0 and with_p.root_children()[1][0] == 10
    without = make_planner("pomcp", m, SolverConfig(**base, pomcp=PomcpConfig(ucb_c_mode="value")))
    without.plan(b)
    assert without.root_children()[1][0] >= 1


def test_noop_redraws_make_the_rollout_uniform_over_state_changing_actions():
    """From findcan's (robot 1, can 1), sensing keeps the state at a cost: with redraws the
    first rollout step is uniform over the other three legal actions (chi-square), and
    sensing is never taken; without redraws it is taken a quarter of the time."""
    t = POMCP(T.tiger(), SolverConfig(pomcp=PomcpConfig(max_nodes=16))).tree
    m = T.findcan()
    s0 = np.array([1, 1, 0], np.int64)
    args = (t.lc,)
    out = np.empty((30_000, 3), np.int64)
    rets = np.empty(len(out))
    K.rollout_successors(
        m.step, m.legal, s0, m.n_actions, 1, 0, seed_stream(5), *args, out, rets, 30
    )
    kinds = {(0, 1, 0): 0, (2, 1, 0): 1, (1, 1, 1): 2}
    counts = np.bincount([kinds[tuple(r)] for r in out.tolist()], minlength=3)
    assert counts.sum() == len(out) and stats.chisquare(counts).pvalue > 1e-3
    K.rollout_successors(
        m.step, m.legal, s0, m.n_actions, 1, 0, seed_stream(5), *args, out, rets, 0
    )
    stay = int((out == s0).all(axis=1).sum())
    assert stats.binomtest(stay, len(out), 0.25).pvalue > 1e-3


def test_out_of_redraws_the_best_draw_of_the_step_stands():
    """Boxed in (every action keeps the one state: check 0, bump -100, sense -1), a step
    that spends its 4 redraws takes the best of its 5 draws, not the last: the step is a
    check unless no draw was one (p (2/3)^5), then sense unless all five were bumps."""
    t = POMCP(T.tiger(), SolverConfig(pomcp=PomcpConfig(max_nodes=16))).tree
    m = T.boxed()
    s0 = np.zeros(1, np.int64)
    args = (t.lc,)
    out = np.empty((30_000, 1), np.int64)
    rets = np.empty(len(out))
    K.rollout_successors(m.step, m.legal, s0, 3, 0, 0, seed_stream(8), *args, out, rets, 4)
    counts = [int((rets == r).sum()) for r in T.BOXED_R]
    p_bump = (1 / 3) ** 5
    p_check = 1 - (2 / 3) ** 5
    expected = np.array([p_check, p_bump, 1 - p_check - p_bump]) * len(rets)
    assert sum(counts) == len(rets)
    assert stats.chisquare(counts, expected).pvalue > 1e-3
    K.rollout_successors(m.step, m.legal, s0, 3, 0, 0, seed_stream(8), *args, out, rets, 0)
    counts = [int((rets == r).sum()) for r in T.BOXED_R]  # no redraws: uniform
    assert stats.chisquare(counts).pvalue > 1e-3


def test_blind_leaves_act_on_another_particle_and_senses_first():
    """With every particle the same, the other particle's policy is the true one, so the
    root value of picking at the can is exact (deterministic); with the can's place unknown,
    a policy blind to it would pick at random, so the planner senses first."""
    m = T.findcan()
    sure = ParticleBelief(m, np.array([[1, 1, 0]] * 40, np.int64))
    cfg = SolverConfig(sims_per_move=3000, seed=3, pomcp=PomcpConfig(mdp_leaf="blind", **T.PLAIN))
    p = make_planner("pomcp", m, cfg)
    a, info = p.plan(sure)
    assert a == T.FC_PICK and info.q[a] == pytest.approx(T.FC_GOAL - T.FC_COST)
    unsure = ParticleBelief.from_initial(m, 300, seed_stream(2))
    p = make_planner("pomcp", m, cfg)
    assert p.plan(unsure)[0] == T.FC_SENSE
    with pytest.raises(Exception, match="mdp_leaf"):
        SolverConfig(pomcp=PomcpConfig(mdp_leaf="blnd"))


def test_cpu_budget_clock_charges_the_planning_thread():
    """budget_clock='cpu': the search stops after its budget of this thread's CPU time,
    however long the wall clock takes on a busy machine."""
    import time

    m = T.findcan()
    b = ParticleBelief.from_initial(m, 100, seed_stream(1))
    p = make_planner("pomcp", m, SolverConfig(time_per_move=0.2, budget_clock="cpu"))
    c0, w0 = time.thread_time(), time.perf_counter()
    _, info = p.plan(b)
    cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
    assert 0.2 <= info.wall_time <= cpu <= wall + 0.05
    with pytest.raises(Exception, match="did you mean 'cpu'"):
        SolverConfig(budget_clock="cpus")


def test_auto_priors_are_on_exactly_when_the_model_has_no_mdp_table():
    """prior_visits / ucb_c_scale None resolve to 0 / 1 with the MDP table and to 10 / 0.2
    without one (here: random-legal rollouts; RockSample(15,15): too many states); the
    searches are the explicit settings' searches, simulation for simulation."""
    assert PomcpConfig().priors_and_scale(True) == (0, 1.0)
    assert PomcpConfig().priors_and_scale(False) == (10, 0.2)
    assert PomcpConfig(prior_visits=3).priors_and_scale(True) == (3, 0.2)
    assert PomcpConfig(prior_visits=0, ucb_c_scale=2.0).priors_and_scale(False) == (0, 2.0)
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 200, seed_stream(4))
    for rollout, explicit in (("mdp", (0, 1.0)), ("random-legal", (10, 0.2))):
        base = dict(sims_per_move=4000, seed=5)
        auto = make_planner("pomcp", m, SolverConfig(**base, pomcp=PomcpConfig(rollout=rollout)))
        n0, scale = explicit
        same = make_planner(
            "pomcp",
            m,
            SolverConfig(
                **base, pomcp=PomcpConfig(rollout=rollout, prior_visits=n0, ucb_c_scale=scale)
            ),
        )
        a1, i1 = auto.plan(b)
        a2, i2 = same.plan(b)
        assert a1 == a2 and np.array_equal(i1.n, i2.n)
        assert np.array_equal(i1.q, i2.q, equal_nan=True) and i1.ucb_c == i2.ucb_c
    with pytest.raises(Exception, match="prior_visits"):
        SolverConfig(pomcp=PomcpConfig(prior_visits=-1))


# ---- prior_states: a node's priors average the states that reach it --------------------------
def _edge_prior(p, node, action):
    """(states averaged, prior value, visits, mean) of ``action``'s edge at ``node``."""
    t = p.tree
    e = int(t.nd[node, 1])
    while e != -1:
        if int(t.ed[e, 1]) == action:
            return int(t.ed[e, 4]), float(t.pq[e]), int(t.ed[e, 3]), float(t.eq[e])
        e = int(t.ed[e, 2])
    raise AssertionError(f"no edge for action {action}")


def _half_and_half(m):
    """findcan's belief with the can at 1 in exactly half of 50 particles (robot at 1)."""
    return ParticleBelief(m, np.array([[1, 1, 0]] * 25 + [[1, 2, 0]] * 25, np.int64))


def test_prior_states_average_the_q_of_the_states_that_reach_a_node():
    """After 'move to 2' (observation 0) the can is at 1 or 2 with 1/2 each. With
    prior_states 1 the edge 'move to 1' there holds one state's table Q; with a large
    prior_states it holds the mean of j values Q1 and k - j values Q2 over the k states
    that reached the node, and j is binomial(k, 1/2)."""
    m = T.findcan()
    b = _half_and_half(m)
    base = dict(sims_per_move=4000, seed=4)
    for m_states in (1, 10**6):
        p = make_planner(
            "pomcp",
            m,
            SolverConfig(
                **base, pomcp=PomcpConfig(prior_visits=5, ucb_c=1000.0, prior_states=m_states)
            ),
        )
        p.plan(b)
        t = p.tree
        child = int(K.find_child(t.nd, t.ed, t.ht, t.root, 2, 0))
        assert child > 0
        q1 = p.mdp.q(np.array([2, 1, 0]), 1, p.depth - 1)
        q2 = p.mdp.q(np.array([2, 2, 0]), 1, p.depth - 1)
        assert abs(q1 - q2) > 0.1
        k, pq, n, _mean = _edge_prior(p, child, 1)
        if m_states == 1:
            assert k == 1 and min(abs(pq - q1), abs(pq - q2)) < 1e-9
            continue
        assert k == int(t.nd[child, 3]) and k >= 100
        j = k * (pq - q2) / (q1 - q2)
        assert abs(j - round(j)) < 1e-6
        assert stats.binomtest(round(j), k, 0.5).pvalue > 1e-3
        assert n >= 5


def test_a_reused_root_re_averages_its_priors_over_the_new_particles():
    """After re-rooting at 'move to 2', the next plan sets every prior-carrying root edge's
    prior to the new particles' mean table Q, and moves its mean by exactly
    prior_visits x (new prior - old prior) / visits."""
    m = T.findcan()
    b = _half_and_half(m)
    cfg = SolverConfig(
        sims_per_move=4000, seed=4, pomcp=PomcpConfig(prior_visits=5, ucb_c=1000.0, prior_states=8)
    )
    p = make_planner("pomcp", m, cfg)
    p.plan(b)
    assert p.update(2, 0)
    before = {a: _edge_prior(p, p.tree.root, a) for a in (0, 1, 3)}
    parts = np.array([[2, 1, 0]] * 30 + [[2, 2, 0]] * 10, np.int64)  # 3:1 now
    p.plan(ParticleBelief(m, parts), 1)  # one simulation: one edge gets one more visit
    moved = 0
    for a, (k0, pq0, n0, mean0) in before.items():
        k, pq, n, mean = _edge_prior(p, p.tree.root, a)
        want = np.mean([p.mdp.q(s, a, p.depth) for s in parts])
        assert k0 >= 1 and k == 40 and pq == pytest.approx(want)
        if n == n0:
            assert mean == pytest.approx(mean0 + 5 * (want - pq0) / n0)
        else:
            moved += 1
    assert moved <= 1
