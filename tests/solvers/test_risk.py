"""The risk bound (``SolverConfig.max_invalid_risk``, ``solvers.risk``) in both planners:
exact invalid probabilities, bounded choices never above the bound, the logged least-risky
fallback, and unchanged decisions without a bound or with bound 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rospomdp.belief import ParticleBelief
from rospomdp.solvers import SolverConfig, SolverConfigError, make_planner
from rospomdp.solvers.risk import invalid_probability
from tests.solvers import pomdp_toys as T

MOVE0, MOVE1, MOVE2, SENSE, PICK = range(5)
ROOT = Path(__file__).resolve().parents[2]
PLACES = ("near_elevator1", "outside_lab211")
PLANNERS = ("pomcp", "despot")


def findcan_belief(rows: list[tuple[int, int, int]]) -> ParticleBelief:
    """FindCan particles [robot, can, holding], one per row (repeat rows for weight)."""
    return ParticleBelief(T.findcan(), np.array(rows, np.int64))


#: robot at 1, the can there in 99 of 100 particles: pick is invalid with probability 0.01
ALMOST_SURE = [(1, 1, 0)] * 99 + [(1, 2, 0)]
#: robot at 0 (2 particles), 1 (3, can there), 2 (4, can there): every action is invalid in
#: at least 2/9 of them (move(0), sense and pick exactly 2/9, move(1) 3/9, move(2) 4/9)
SPREAD = [(0, 1, 0)] * 2 + [(1, 1, 0)] * 3 + [(2, 2, 0)] * 4


def config(eps: float | None = None, sims: int = 3000) -> SolverConfig:
    return SolverConfig(sims_per_move=sims, seed=3, max_invalid_risk=eps)


def test_invalid_probability_is_the_share_of_particles_where_the_action_is_not_legal():
    m = T.findcan()
    rows = [(1, 1, 0)] * 7 + [(1, 2, 0)] * 3
    got = invalid_probability(m, np.array(rows, np.int64))
    np.testing.assert_array_equal(got, [0.0, 1.0, 0.0, 0.0, 0.3])
    spread = invalid_probability(m, np.array(SPREAD, np.int64))
    np.testing.assert_allclose(spread, [2 / 9, 3 / 9, 4 / 9, 2 / 9, 2 / 9])
    only = invalid_probability(m, np.array(SPREAD, np.int64), np.array([MOVE2, PICK]))
    np.testing.assert_allclose(only, [4 / 9, 2 / 9])


@pytest.mark.parametrize("name", PLANNERS)
def test_a_bounded_planner_never_takes_an_action_above_the_bound(name):
    m = T.findcan()
    free = make_planner(name, m, config())
    a, info = free.plan(findcan_belief(ALMOST_SURE))
    assert a == PICK and info.invalid_risk == pytest.approx(0.01)  # the risk worth taking
    assert not info.risk_fallback
    at_bound = make_planner(name, m, config(0.01))  # the bound is inclusive
    assert at_bound.plan(findcan_belief(ALMOST_SURE))[0] == PICK
    for eps in (0.0, 0.005):
        a, info = make_planner(name, m, config(eps)).plan(findcan_belief(ALMOST_SURE))
        assert a != PICK and a != MOVE1
        assert info.invalid_risk == 0.0 and not info.risk_fallback
        assert info.to_dict()["invalid_risk"] == 0.0


@pytest.mark.parametrize("name", PLANNERS)
def test_without_a_qualifying_action_the_least_risky_best_valued_one_is_a_fallback(name):
    m = T.findcan()
    a, info = make_planner(name, m, config(0.1)).plan(findcan_belief(SPREAD))
    least = (MOVE0, SENSE, PICK)
    assert a in least and info.risk_fallback and not info.fallback
    assert info.invalid_risk == pytest.approx(2 / 9)
    valued = [b for b in least if not np.isnan(info.q[b])]
    assert info.q[a] == max(info.q[b] for b in valued)
    assert info.to_dict()["risk_fallback"] is True
    # a bound the least risky actions meet: the same search, no fallback
    a2, info2 = make_planner(name, m, config(2 / 9)).plan(findcan_belief(SPREAD))
    assert not info2.risk_fallback and info2.invalid_risk <= 2 / 9


@pytest.mark.parametrize("name", PLANNERS)
def test_no_bound_and_bound_one_decide_exactly_as_before(name):
    m = T.findcan()
    runs = []
    for eps in (None, 1.0):
        p = make_planner(name, m, config(eps, sims=400))
        out = []
        for rows in (ALMOST_SURE, SPREAD, [(1, 1, 0)] * 6 + [(1, 2, 0)] * 4):
            a, info = p.plan(findcan_belief(rows))
            out.append((a, info.q.tolist(), info.n.tolist(), info.simulations))
            p.update(a, 0)
        runs.append(out)
    np.testing.assert_equal(runs[0], runs[1])


@pytest.mark.parametrize("name", PLANNERS)
def test_a_fallback_is_an_event_of_the_episode_log(name):
    """ARMadillo with the robot's place unknown (near_elevator1 or outside_lab211, half the
    particles each): every action is invalid in at least half of them, so with EPS = 0.1 the
    first step is a logged fallback to a least risky (0.5) action."""
    from rospomdp.execution.loop import Episode, EpisodeConfig
    from rospomdp.execution.session import compile_path
    from rospomdp.execution.world import SimulatedWorld

    c = compile_path(ROOT / "examples" / "armadillo")
    planner = make_planner(name, c, SolverConfig(sims_per_move=100, seed=1, max_invalid_risk=0.1))
    ep = Episode(c, planner, SimulatedWorld(c, seed=1, world=1), EpisodeConfig(seed=1, max_steps=1))
    rows = ep.belief.particles.copy()
    here, there = (ep.state_names.index(f"near(armadillo,{p})") for p in PLACES)
    rows[::2, here], rows[::2, there] = 0, 1
    ep.belief = ParticleBelief(c, rows)
    risk = invalid_probability(c, rows)
    assert risk.min() == 0.5
    ep.run()
    events = [r for r in ep.log.records if r.get("type") == "event"]
    step = next(r for r in ep.log.records if r.get("type") == "step")
    assert [e["event"] for e in events] == ["risk_fallback"]
    assert events[0]["action"] == step["action"] and events[0]["invalid_risk"] == 0.5
    assert step["planning"]["risk_fallback"] and step["planning"]["invalid_risk"] == 0.5


def test_bound_must_be_a_probability():
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(SolverConfigError, match="max_invalid_risk"):
            SolverConfig(max_invalid_risk=bad)
