"""The planner's root top-up by history replay and the automatic UCB constant's modes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from rospomdp.belief import ParticleBelief
from rospomdp.solvers import PomcpConfig, SolverConfig, SolverConfigError, make_planner
from tests.solvers import pomdp_toys as T

LISTEN, OPEN_LEFT, OPEN_RIGHT = 0, 1, 2
HEARD_RIGHT = 1


def _overconfident_tiger(replayable: bool = True) -> ParticleBelief:
    """Two 'heard right' listens: posterior P(right) = 0.85^2 / (0.85^2 + 0.15^2) = 0.97, but
    kept as 80 particles that all say right (as an 80-particle belief often does)."""
    m = T.tiger(horizon=3)
    hist = [(LISTEN, HEARD_RIGHT), (LISTEN, HEARD_RIGHT)]
    return ParticleBelief(m, np.ones((80, 1), np.int64), history=hist, replayable=replayable)


def test_root_top_up_draws_the_exact_posterior():
    """The replayed samples are exact posterior samples: their share of 'tiger left' matches
    0.15^2 / (0.85^2 + 0.15^2) (binomial test, fixed seed)."""
    b = _overconfident_tiger()
    p = make_planner(
        "pomcp", b.compiled, SolverConfig(seed=3, pomcp=PomcpConfig(root_particles=4080))
    )
    sample = p._root_sample(b, b.particles)
    assert sample.shape == (4080, 1) and (sample[:80] == 1).all()
    left = int((sample[80:, 0] == 0).sum())
    p_left = 0.15**2 / (0.85**2 + 0.15**2)
    assert stats.binomtest(left, 4000, p_left).pvalue > 1e-3
    assert len(b) == 80  # the belief itself is untouched


def test_root_top_up_prices_the_hidden_risk():
    """Without the top-up the search sees no risk and values opening left at +10; with it the
    value is the exact posterior's (0.97 * 10 - 0.03 * 100 = 6.7)."""
    b = _overconfident_tiger()
    m = b.compiled
    exact = T.tiger_exact_q(0.85**2 / (0.85**2 + 0.15**2), 3, m.discount)
    blind = make_planner("pomcp", m, SolverConfig(sims_per_move=20_000, seed=1))
    _, info0 = blind.plan(b)
    assert info0.q[OPEN_LEFT] == 10.0
    cfg = SolverConfig(sims_per_move=20_000, seed=1, pomcp=PomcpConfig(root_particles=2000))
    _, info1 = make_planner("pomcp", m, cfg).plan(b)
    assert abs(info1.q[OPEN_LEFT] - exact[OPEN_LEFT]) < 1.0


def test_root_top_up_needs_a_replayable_belief():
    """A hand-made belief (not the prior conditioned on its history) is searched as it is."""
    b = _overconfident_tiger(replayable=False)
    p = make_planner("pomcp", b.compiled, SolverConfig(pomcp=PomcpConfig(root_particles=1000)))
    assert p._root_sample(b, b.particles).shape == (80, 1)
    assert ParticleBelief.from_initial(b.compiled, 5, np.zeros(1, np.uint64)).replayable
    assert _overconfident_tiger().copy().replayable


def test_value_mode_uses_the_mdp_value_spread():
    """ucb_c_mode='value': c = scale * (max - min) of the mdp table's full-horizon values,
    not the one-step reward spread (~1100 on FindCan)."""
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 200, np.zeros(1, np.uint64))
    cfg = SolverConfig(
        sims_per_move=2000, seed=0, pomcp=PomcpConfig(ucb_c_mode="value", ucb_c_scale=0.5)
    )
    p = make_planner("pomcp", m, cfg)
    _, info = p.plan(b)
    spread = p.mdp.spread()
    assert 0 < spread < 1000
    assert info.ucb_c == pytest.approx(0.5 * spread)
    _, info_r = make_planner(
        "pomcp", m, SolverConfig(sims_per_move=2000, seed=0, pomcp=PomcpConfig(**T.PLAIN))
    ).plan(b)
    assert info_r.ucb_c > 1000  # the invalid pick (-1000) and the goal (+100) set it


def test_return_mode_follows_the_returns_spread():
    """ucb_c_mode='return': c is the standard deviation of the root returns once 32 were
    seen; on a one-step tiger with a known tiger the returns are -1, 10, -100, 10, ..."""
    m = T.tiger(horizon=1)
    b = ParticleBelief(m, np.ones((10, 1), np.int64))
    cfg = SolverConfig(
        sims_per_move=3, seed=0, pomcp=PomcpConfig(**{**T.PLAIN, "ucb_c_mode": "return"})
    )
    _, info = make_planner("pomcp", m, cfg).plan(b)
    assert info.ucb_c == pytest.approx(110.0)  # fewer than 32 returns: the reward spread
    p = make_planner("pomcp", m, cfg)
    _, info = p.plan(b, 5000)
    g = np.repeat([-1.0, 10.0, -100.0], info.n[[LISTEN, OPEN_LEFT, OPEN_RIGHT]])
    assert info.ucb_c == pytest.approx(g.std(ddof=1), rel=1e-9)


def test_config_errors_for_the_new_fields():
    with pytest.raises(SolverConfigError, match="did you mean 'value'"):
        SolverConfig(pomcp=PomcpConfig(ucb_c_mode="valeu"))
    with pytest.raises(SolverConfigError, match="root_particles"):
        SolverConfig(pomcp=PomcpConfig(root_particles=-1))
    with pytest.raises(SolverConfigError, match="root_replay_tries"):
        SolverConfig(root_replay_tries=-1)
