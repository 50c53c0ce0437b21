"""AR-DESPOT: exact on its own scenarios, convergent to the exact value, deterministic, and
pricing hidden-state invalid actions."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from rospomdp.belief import ParticleBelief
from rospomdp.solvers import DESPOT, DespotConfig, SolverConfig, SolverConfigError, make_planner
from rospomdp.solvers import despot_kernel as D
from rospomdp.solvers.base import DESPOT_LOWER
from tests.solvers import pomdp_toys as T

LISTEN = 0


def tiger_belief(m, n: int = 1000) -> ParticleBelief:
    return ParticleBelief(m, np.array([[1]] * (n // 2) + [[0]] * (n - n // 2), np.int64))


def _brute_force(m, roots: np.ndarray, seed: np.uint64, dmax: int) -> float:
    """The best value over every policy tree on the scenarios (exhaustive, no bounds):
    sum over the scenarios of their discounted rewards / K, maximised action by action."""
    k = len(roots)
    rng = np.zeros(1, np.uint64)
    out = np.empty(roots.shape[1], np.int64)

    def value(ids: list[int], states: list[np.ndarray], d: int) -> float:
        if d >= dmax or not ids:
            return 0.0
        acts = sorted({a for s in states for a in range(m.n_actions) if m.legal(s, a)})
        best = -np.inf
        for a in acts:
            total = 0.0
            groups: dict[int, tuple[list[int], list[np.ndarray]]] = {}
            for i, s in zip(ids, states, strict=True):
                D.scenario_stream(rng, seed, i, d)
                obs, r, done = m.step(s, a, out, rng)
                total += m.discount**d * r / k
                if not done:
                    g = groups.setdefault(int(obs), ([], []))
                    g[0].append(i)
                    g[1].append(out.copy())
            total += sum(value(gi, gs, d + 1) for gi, gs in groups.values())
            best = max(best, total)
        return best

    return value(list(range(k)), [r.copy() for r in roots], 0)


@pytest.mark.parametrize("lower", ["table", "rollout", "repeat", "best"])
def test_converged_tree_is_the_exact_optimum_on_its_scenarios(lower):
    """With lambda = 0 and the gap closed, the root's lower bound is the best policy value
    on the K scenarios, which exhaustive search over every policy tree computes directly."""
    m = T.tiger(horizon=3)
    p = DESPOT(m, SolverConfig(seed=3, despot=DespotConfig(scenarios=60, lam=0.0, lower=lower)))
    roots = np.array([[i % 2] for i in range(60)], np.int64)
    seed = np.uint64(12345)
    w = p.workers[0]
    table = p.bounds.prepare(roots, w.lc)
    w.ip[D.I_DEPTH] = 3
    w.ip[D.I_LOWER] = DESPOT_LOWER[lower]
    w.fp[D.F_RMAX] = p.bounds.rmax
    w.fp[D.F_INVALID] = p.bounds.invalid_penalty
    w.tree.cnt[:] = 0
    ran = D.search(
        m.step, m.legal, roots, seed, 10_000, w.tree, w.lc, table, p.bounds.abstract, w.fp, w.ip
    )
    assert ran < 10_000  # converged: the gap closed before the budget ran out
    lo, up = w.tree.bf[0, D.B_L], w.tree.bf[0, D.B_MU]
    assert lo == pytest.approx(up, abs=1e-9)
    assert lo == pytest.approx(_brute_force(m, roots, seed, 3), abs=1e-9)


def test_tiger_converges_to_the_exact_value():
    """The root's value over many scenarios approaches the exact finite-horizon value (the
    mean over seeds of the sampled optimum; its optimism shrinks with K)."""
    m = T.tiger(horizon=4)
    exact = T.tiger_exact_q(0.5, 4, m.discount)
    vals = []
    for seed in range(5):
        cfg = SolverConfig(seed=seed, despot=DespotConfig(scenarios=8000, lam=0.0))
        p = make_planner("despot", m, cfg)
        a, info = p.plan(tiger_belief(m), 5000)
        assert a == LISTEN and info.action_name == "listen"
        lo, up = p.root_bounds()
        assert up - lo < 1e-6
        vals.append(info.q[LISTEN])
    assert abs(np.mean(vals) - exact[LISTEN]) < 0.5


def test_same_seed_same_decisions():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 200, np.array([7], np.uint64))
    runs = []
    for _ in range(2):
        p = make_planner("despot", m, SolverConfig(seed=11, despot=DespotConfig(scenarios=100)))
        acts = []
        for _ in range(3):
            a, info = p.plan(b, 50)
            acts.append((a, info.simulations, info.tree_nodes, tuple(np.nan_to_num(info.q))))
        runs.append(acts)
    assert runs[0] == runs[1]


def test_threads_are_deterministic_and_split_the_trials():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 200, np.array([3], np.uint64))
    cfg = SolverConfig(seed=2, threads=2, despot=DespotConfig(scenarios=100))
    out = [make_planner("despot", m, cfg).plan(b, 41)[1] for _ in range(2)]
    assert out[0].simulations <= 41 and out[0].simulations == out[1].simulations
    assert np.array_equal(np.nan_to_num(out[0].q), np.nan_to_num(out[1].q))


def test_findcan_senses_before_picking_hidden_state_invalid_is_priced():
    """Picking is legal only where the can is (hidden): DESPOT's candidate actions are the
    union over its scenarios, so the invalid pick's -1000 is in the value and it senses."""
    m = T.findcan()
    b = ParticleBelief(m, np.array([[1, 1, 0]] * 60 + [[1, 2, 0]] * 40, np.int64))
    p = make_planner("despot", m, SolverConfig(seed=0, despot=DespotConfig(scenarios=300)))
    a, info = p.plan(b, 2000)
    assert a == T.FC_SENSE
    assert info.q[T.FC_PICK] < info.q[T.FC_SENSE]


def test_config_errors():
    with pytest.raises(SolverConfigError, match="scenarios"):
        DespotConfig(scenarios=0)
    with pytest.raises(SolverConfigError, match="did you mean 'table'"):
        DespotConfig(lower="tabel")
    with pytest.raises(SolverConfigError, match="xi"):
        DespotConfig(xi=1.5)


def test_scenario_streams_are_distinct_and_repeatable():
    rng = np.zeros(1, np.uint64)
    seen = set()
    for i in range(50):
        for d in range(50):
            D.scenario_stream(rng, np.uint64(9), i, d)
            seen.add(int(rng[0]))
    assert len(seen) == 2500
    D.scenario_stream(rng, np.uint64(9), 3, 4)
    a = int(rng[0])
    D.scenario_stream(rng, np.uint64(9), 3, 4)
    assert int(rng[0]) == a


def test_scenario_streams_draw_uniform_independent_numbers():
    """chi-square: the first draw of the streams of 100 x 100 (scenario, depth) pairs is
    uniform, and so is the pair (draw at depth d, draw at depth d + 1) on a 5 x 5 grid."""
    from scipy import stats

    from rospomdp.compile.rng import rand01

    @njit
    def first_draws(seed, n_i, n_d, out):  # pragma: no cover - compiled
        rng = np.zeros(1, np.uint64)
        for i in range(n_i):
            for d in range(n_d):
                D.scenario_stream(rng, seed, i, d)
                out[i, d] = rand01(rng)

    u = np.empty((100, 100))
    first_draws(np.uint64(77), 100, 100, u)
    assert stats.chisquare(np.histogram(u, bins=20, range=(0, 1))[0]).pvalue > 1e-3
    a = np.floor(u[:, :-1] * 5).astype(int).ravel()
    b = np.floor(u[:, 1:] * 5).astype(int).ravel()
    assert stats.chisquare(np.bincount(a * 5 + b, minlength=25)).pvalue > 1e-3
