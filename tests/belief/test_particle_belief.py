"""ParticleBelief: initial sampling, rejection update vs exact Bayes, invalid observations,
depletion, reinvigoration by history replay, summaries, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from rospomdp.belief import BeliefDepletedError, ParticleBelief
from rospomdp.compile.rng import seed_stream
from rospomdp.errors import RospomdpError
from tests.solvers import pomdp_toys as T

SENSE, PICK = T.FC_SENSE, T.FC_PICK
ALPHA = 1e-3


def _chi2_ok(counts: np.ndarray, probs: np.ndarray) -> float:
    expected = probs * counts.sum()
    return stats.chisquare(counts, expected).pvalue


def _findcan_exact_prior(n: int) -> np.ndarray:
    """n particles in the exact prior proportions (robot 1, can 1 w.p. 0.6, not holding)."""
    n1 = round(n * T.FC_P_CAN1)
    return np.array([[1, 1, 0]] * n1 + [[1, 2, 0]] * (n - n1), np.int64)


def _sense_posterior(prior_can1: float, readings: list[int]) -> float:
    """Exact P(can at 1) after sensing at location 1 with the given readings."""
    p1, p2 = prior_can1, 1 - prior_can1
    for seen in readings:
        l1 = T.FC_SENSE_ACC if seen else 1 - T.FC_SENSE_ACC
        l2 = 1 - T.FC_SENSE_ACC if seen else T.FC_SENSE_ACC
        p1, p2 = p1 * l1, p2 * l2
    return p1 / (p1 + p2)


def test_from_initial_matches_prior():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 20000, seed_stream(7))
    assert b.particles.shape == (20000, 3) and b.particles.dtype == np.int64
    assert np.all(b.particles[:, 0] == 1) and np.all(b.particles[:, 2] == 0)
    counts = np.array([(b.particles[:, 1] == 1).sum(), (b.particles[:, 1] == 2).sum()])
    assert _chi2_ok(counts, np.array([0.6, 0.4])) > ALPHA


@pytest.mark.parametrize("readings", [[1], [0], [1, 1], [1, 0, 1]])
def test_rejection_update_matches_exact_bayes(readings):
    """The prior particles are in exact proportions, so the updated set is an i.i.d. sample of
    the exact posterior: chi-square on the can's location."""
    m = T.findcan()
    n = 20000
    b = ParticleBelief(m, _findcan_exact_prior(n))
    rng = seed_stream(11)
    for seen in readings[:1]:
        st = b.update(SENSE, seen, rng)
        assert st.survivors == n and not st.reinvigorated
    if len(readings) > 1:  # later steps: exact prior proportions again, then update once more
        p = _sense_posterior(T.FC_P_CAN1, readings[:-1])
        n1 = round(n * p)
        b = ParticleBelief(m, np.array([[1, 1, 0]] * n1 + [[1, 2, 0]] * (n - n1)))
        p_prior = n1 / n
        b.update(SENSE, readings[-1], rng)
    else:
        p_prior = T.FC_P_CAN1
    post = _sense_posterior(p_prior, readings[-1:])
    counts = np.array([(b.particles[:, 1] == 1).sum(), (b.particles[:, 1] == 2).sum()])
    assert _chi2_ok(counts, np.array([post, 1 - post])) > ALPHA


def test_tiger_listen_posterior_chi_square():
    m = T.tiger()
    n = 30000
    b = ParticleBelief(m, np.array([[0]] * (n // 2) + [[1]] * (n // 2)))
    b.update(0, 1, seed_stream(3))  # heard the tiger on the right
    counts = np.array([(b.particles[:, 0] == 0).sum(), (b.particles[:, 0] == 1).sum()])
    assert _chi2_ok(counts, np.array([0.15, 0.85])) > ALPHA


def test_invalid_observation_keeps_states_where_the_action_is_illegal():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 500, seed_stream(1))
    st = b.update(PICK, -1, seed_stream(2))
    assert st.survivors == 500
    assert np.all(b.particles == np.array([1, 2, 0]))  # the can must be at 2
    b2 = ParticleBelief.from_initial(m, 500, seed_stream(1))
    b2.update(PICK, 0, seed_stream(2))
    assert np.all(b2.particles == np.array([1, 1, 1]))  # picked: holding, can was at 1


def test_depletion_raises_typed_error_and_leaves_belief_unchanged():
    m = T.findcan()
    b = ParticleBelief.from_initial(m, 50, seed_stream(1))
    before = b.particles.copy()
    with pytest.raises(BeliefDepletedError) as exc:
        b.update(0, 1, seed_stream(2), max_tries=2000)  # move never observes 1
    assert isinstance(exc.value, RospomdpError)
    assert exc.value.action == 0 and exc.value.obs == 1
    assert "move(0)" in str(exc.value) and "observation 1" in str(exc.value)
    assert np.array_equal(b.particles, before) and b.history == []


def test_reinvigoration_replays_history_from_the_prior():
    """All particles say 'can at 1', yet pick was invalid: rejection keeps nothing, the replay
    of the history from fresh initial samples refills the belief with 'can at 2' states."""
    m = T.findcan()
    b = ParticleBelief(m, np.array([[1, 1, 0]] * 40))
    st = b.update(PICK, -1, seed_stream(5), max_tries=500)
    assert st.survivors == 0 and st.replayed == 40 and st.reinvigorated
    assert np.all(b.particles == np.array([1, 2, 0]))
    assert b.history == [(PICK, -1)]


def test_reinvigoration_respects_the_whole_history():
    """After 'sensed seen twice' the replayed particles follow the exact two-reading posterior
    (chi-square), not the prior."""
    m = T.findcan()
    n = 20000
    b = ParticleBelief(m, np.array([[1, 1, 0]]), n_target=n, history=[(SENSE, 1)])
    # the single particle always says can@1; a 'not seen' reading is possible there (p 0.2),
    # so force replay for everything with min_survivors > n
    st = b.update(SENSE, 1, seed_stream(8), min_survivors=n + 1, max_tries=1, replay_tries=10**6)
    assert st.survivors == 1 and st.replayed == n - 1
    post = _sense_posterior(T.FC_P_CAN1, [1, 1])
    replayed = b.particles[1:]
    counts = np.array([(replayed[:, 1] == 1).sum(), (replayed[:, 1] == 2).sum()])
    assert _chi2_ok(counts, np.array([post, 1 - post])) > ALPHA


def test_too_few_tries_keeps_the_survivors():
    m = T.findcan()
    b = ParticleBelief(m, _findcan_exact_prior(100))
    st = b.update(SENSE, 1, seed_stream(3), max_tries=30, replay_tries=0)
    assert 0 < st.survivors <= 30 and len(b) == st.survivors and b.n_target == 100


def test_same_seed_same_particles():
    m = T.findcan()
    runs = []
    for _ in range(2):
        b = ParticleBelief.from_initial(m, 300, seed_stream(42))
        rng = seed_stream(43)
        b.update(SENSE, 1, rng)
        b.update(SENSE, 0, rng)
        runs.append(b.particles.copy())
    assert np.array_equal(runs[0], runs[1])
    b3 = ParticleBelief.from_initial(m, 300, seed_stream(44))
    assert not np.array_equal(b3.particles, runs[0])


def test_summaries():
    m = T.findcan()
    parts = np.array([[1, 1, 0]] * 6 + [[1, 2, 0]] * 3 + [[2, 2, 1]] * 1)
    b = ParticleBelief(m, parts)
    marg = b.marginal_table()
    assert marg == {"robot": 1.0, "can": 1.0, "holding": pytest.approx(0.1)}
    assert b.distribution(1) == {1: 0.6, 2: 0.4}
    worlds = b.worlds(top=2)
    assert [tuple(w) for w, _ in worlds] == [(1, 1, 0), (1, 2, 0)]
    assert [p for _, p in worlds] == [0.6, 0.3]
    with pytest.raises(RospomdpError, match="has no goal"):  # the toy has no goal hook
        b.goal_probability()
    assert b.goal_probability(lambda s: bool(s[2] == 1)) == pytest.approx(0.1)
    m.goal = lambda s: bool(s[1] == 2)
    try:
        assert b.goal_probability() == pytest.approx(0.4)
    finally:
        del m.goal


def test_bad_particle_shape_is_refused():
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        ParticleBelief(T.findcan(), np.zeros((4, 2), np.int64))


def test_uninformative_observation_does_not_drift_the_belief():
    """A move always observes 0: the update must map the particle set one to one (the can's
    marginal stays exactly 0.6), not resample it with replacement."""
    m = T.findcan()
    b = ParticleBelief(m, _findcan_exact_prior(80))
    rng = seed_stream(4)
    for a in (2, 1, 2, 1, 2, 1):
        st = b.update(a, 0, rng)
        assert st.survivors == 80 and st.tries == 80
        assert (b.particles[:, 1] == 1).sum() == 48
