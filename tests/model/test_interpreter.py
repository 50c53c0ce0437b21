"""The reference interpreter on a tiny hand-built model: semantics read off the outcomes."""

import numpy as np
import pytest
from scipy.stats import chisquare

from rospomdp.errors import ModelCheckError
from rospomdp.model import INVALID, check_model
from rospomdp.model.interpreter import (
    array_to_state,
    initial_worlds,
    is_legal,
    sample_initial_state,
    state_to_array,
    step,
)
from tests.model.toy import toy_model


def _action(m, name):
    return m.grounding.actions[m.grounding.action_index(name)]


def test_toy_checks_and_grounds():
    m = toy_model()
    check_model(m)
    g = m.grounding
    # move grounded for every loc (the precondition depends on the state), sense/pick likewise
    assert g.n_actions_unpruned == 9 and len(g.actions) == 9
    assert g.state.size == 3 + 3 + 1


def test_initial_worlds_and_sampler():
    m = toy_model()
    worlds = initial_worlds(m)
    assert sorted(round(p, 6) for p, _ in worlds) == [0.3, 0.7]
    rng = np.random.default_rng(1)
    n = 4000
    at_a = sum(sample_initial_state(m, rng)[("can_at", (0,))] for _ in range(n))
    assert chisquare([at_a, n - at_a], [0.7 * n, 0.3 * n]).pvalue > 1e-3


def test_invalid_action_keeps_state_and_pays_penalty():
    m = toy_model(penalty=-77)
    s = dict(initial_worlds(m)[0][1])  # can at a, robot at b
    pick_b = _action(m, "pick(b)")
    assert not is_legal(m, s, pick_b)
    nxt, obs, r, done = step(m, s, pick_b, np.random.default_rng(0))
    assert nxt == s and obs == INVALID and r == -77 and not done


def test_sense_noise_and_move_success():
    m = toy_model()
    rng = np.random.default_rng(2)
    worlds = dict((round(p, 1), s) for p, s in initial_worlds(m))
    s = dict(worlds[0.7])
    s[("at", (1,))], s[("at", (0,))] = False, True  # robot at a where the can is
    sense = _action(m, "sense(a)")
    seen = sum(step(m, s, sense, rng)[1] == (1,) for _ in range(2000))
    assert chisquare([seen, 2000 - seen], [1600, 400]).pvalue > 1e-3
    move = _action(m, "move(b)")
    moved = 0
    for _ in range(2000):
        nxt, obs, r, done = step(m, s, move, rng)
        assert r == -1.0 and obs == (0,)
        moved += nxt[("at", (1,))]
        assert nxt[("at", (0,))] == (not nxt[("at", (1,))])
    assert chisquare([moved, 2000 - moved], [1800, 200]).pvalue > 1e-3


def test_goal_is_terminal_and_paid():
    m = toy_model()
    s = dict(initial_worlds(m)[0][1])
    s[("at", (1,))], s[("at", (0,))] = False, True
    pick = _action(m, "pick(a)")
    rng = np.random.default_rng(3)
    results = [step(m, s, pick, rng) for _ in range(200)]
    done = [r for r in results if r[3]]
    assert done and all(r[2] == 10.0 and not r[0][("can_at", (0,))] for r in done)
    assert all(r[2] == 0.0 and not r[3] for r in results if not r[3])


def test_array_round_trip():
    m = toy_model()
    s = sample_initial_state(m, np.random.default_rng(4))
    assert array_to_state(m, state_to_array(m, s)) == s


def test_check_reports_faults_with_source():
    from dataclasses import replace

    from rospomdp.model.expr import Fluent, Var

    m = toy_model()
    bad = replace(m.actions["sense"], precondition=Fluent("att", (Var("?l"),)))
    m2 = replace(m, actions={**m.actions, "sense": bad})
    with pytest.raises(ModelCheckError) as e:
        check_model(m2)
    assert "undefined fluent 'att'" in str(e.value) and "did you mean 'at'" in str(e.value)
