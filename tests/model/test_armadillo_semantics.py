"""The ARMadillo model read from PLPs behaves as the paper says (chi-square, fixed seeds),
with the upstream bugs fixed: sense_object's symmetric noise, 0.93 success of every Achieve
action, push_button opening only its own door, a terminal goal paid once, invalid actions."""

from __future__ import annotations

import shutil
from collections import Counter

import numpy as np
import pytest
from scipy.stats import chisquare

from rospomdp.io.plp import read_plp_folder
from rospomdp.model.interpreter import initial_worlds, sample_initial_state, step
from rospomdp.model.pomdp import INVALID, Model
from tests.io.plp.conftest import ICAPS, OURS, REF

FOLDERS = [pytest.param(OURS, id="ours")]
if REF.is_dir():
    FOLDERS.append(pytest.param(ICAPS, id="paper"))


@pytest.fixture(params=FOLDERS)
def model(request) -> Model:
    return read_plp_folder(request.param, invalid_penalty=-3400)


@pytest.fixture
def ours() -> Model:
    """Our copy only: the paper's folder builds the same model (same content hash, tested in
    tests/io/plp), so the long statistical tests run once."""
    return read_plp_folder(OURS)


def key(m: Model, fluent: str, *objs: str):
    f = m.fluents[fluent]
    return fluent, tuple(m.types[t].index(o) for t, o in zip(f.params, objs, strict=True))


def act(m: Model, name: str):
    g = m.grounding
    return g.actions[g.action_index(name)]


def obs_value(m: Model, obs, fluent: str) -> str:
    """The symbol of observation fluent ``fluent`` in an observation tuple."""
    i = m.grounding.observ.index[(fluent, ())]
    return m.types[m.fluents[fluent].range].objects[obs[i]]


def world(m: Model, i: int) -> dict:
    """Initial world 1 (can in the corridor) or 2 (can outside lab 211)."""
    worlds = initial_worlds(m)
    p, s = worlds[i - 1]
    can_there = key(m, "object_at", "can", "corridor" if i == 1 else "outside_lab211")
    assert s[can_there] and p == (0.6 if i == 1 else 0.4)
    return dict(s)


def until_success(m: Model, s: dict, name: str, rng: np.random.Generator) -> dict:
    a = act(m, name)
    fluent = m.actions[a.schema].observes[0]
    for _ in range(100):
        s2, o, _, _ = step(m, s, a, rng)
        if obs_value(m, o, fluent) == "success":
            return s2
    raise AssertionError(f"{name} never succeeded")


def test_initial_state_sampler(model):
    rng = np.random.default_rng(11)
    n = 3000
    c = Counter()
    for _ in range(n):
        s = sample_initial_state(model, rng)
        c[
            s[key(model, "object_at", "can", "corridor")],
            s[key(model, "object_at", "can", "outside_lab211")],
        ] += 1
    assert set(c) == {(True, False), (False, True)}
    _, p = chisquare([c[True, False], c[False, True]], [0.6 * n, 0.4 * n])
    assert p > 1e-3


@pytest.mark.slow
def test_sense_object_at_corridor(ours):
    model = ours
    rng = np.random.default_rng(2020)
    sense = act(model, "sense_object(armadillo,can,corridor)")
    n = 1000
    expected = {1: (0.792, 0.198, 0.01), 2: (0.198, 0.792, 0.01)}
    for w in (1, 2):
        s = until_success(
            model, world(model, w), "robot_navigation(armadillo,near_elevator1,corridor)", rng
        )
        assert s[key(model, "near", "armadillo", "corridor")]
        c = Counter()
        for _ in range(n):
            s2, o, r, done = step(model, s, sense, rng)
            assert s2 == s and r == -120 and not done
            c[obs_value(model, o, "obsrv_sense_object")] += 1
        counts = [c["observed_true"], c["observed_false"], c["failure"]]
        assert sum(counts) == n
        _, p = chisquare(counts, [x * n for x in expected[w]])
        assert p > 1e-3, (w, counts)
        _, p_other = chisquare(counts, [x * n for x in expected[3 - w]])
        assert p_other < 1e-9  # the test tells the two worlds apart


def _achieve_cases(m: Model):
    """(ground action, state where it is legal, the fluent its success sets true)."""
    w1 = world(m, 1)
    at_corridor = dict(w1)
    at_corridor[key(m, "near", "armadillo", "near_elevator1")] = False
    at_corridor[key(m, "near", "armadillo", "corridor")] = True
    holding = dict(w1)
    holding[key(m, "near", "armadillo", "near_elevator1")] = False
    holding[key(m, "near", "armadillo", "auditorium")] = True
    holding[key(m, "object_at", "can", "corridor")] = False
    holding[key(m, "holding", "armadillo", "can")] = True
    holding[key(m, "hand_empty", "armadillo")] = False
    return [
        (
            "robot_navigation(armadillo,near_elevator1,corridor)",
            w1,
            key(m, "near", "armadillo", "corridor"),
        ),
        ("push_button(armadillo,near_elevator1,up)", w1, key(m, "door_is_open", "near_elevator1")),
        (
            "pick_unknown(armadillo,can,corridor)",
            at_corridor,
            key(m, "holding", "armadillo", "can"),
        ),
        (
            "place_unknown(armadillo,can,table3,auditorium)",
            holding,
            key(m, "object_at", "can", "auditorium"),
        ),
    ]


@pytest.mark.slow
def test_achieve_success_probability(ours):
    model = ours
    rng = np.random.default_rng(93)
    n = 400
    cases = _achieve_cases(model)
    assert {c[0].split("(")[0] for c in cases} == {
        a.name for a in model.actions.values() if dict(a.meta)["plp"] == "achieve"
    }
    for name, s, effect in cases:
        a = act(model, name)
        cost = -float(dict(model.actions[a.schema].meta)["cost"])
        assert not s[effect]
        succ = 0
        for _ in range(n):
            s2, o, r, done = step(model, s, a, rng)
            assert r == cost and not done
            ok = obs_value(model, o, f"obsrv_{a.schema}") == "success"
            assert s2[effect] == ok  # effects exactly on success
            if not ok:
                assert s2 == s  # a failure changes nothing
            succ += ok
        _, p = chisquare([succ, n - succ], [0.93 * n, 0.07 * n])
        assert p > 1e-3, (name, succ)


def test_push_button_opens_only_its_own_door(tmp_path):
    # a second button: `down` calls the elevator at the corridor
    folder = tmp_path / "two_doors"
    shutil.copytree(OURS, folder)
    env = folder / "environment_armadillo.xml"
    text = env.read_text()
    extra = (
        '<state_variable_with_value><state_variable type="buttton_associated">'
        '<param name="down"/><param name="corridor"/></state_variable><value>true</value>'
        "</state_variable_with_value>\n"
    )
    env.write_text(text.replace("<assign_constants_values>", "<assign_constants_values>\n" + extra))
    m = read_plp_folder(folder)
    pushes = sorted(a.name for a in m.grounding.actions if a.schema == "push_button")
    assert pushes == [
        "push_button(armadillo,corridor,down)",
        "push_button(armadillo,near_elevator1,up)",
    ]
    rng = np.random.default_rng(5)
    doors = [key(m, "door_is_open", loc) for loc in m.objects("discrete_location")]
    s = world(m, 1)
    s1 = until_success(m, s, "push_button(armadillo,near_elevator1,up)", rng)
    assert [d for d in doors if s1[d]] == [key(m, "door_is_open", "near_elevator1")]
    s2 = until_success(m, s1, "robot_navigation(armadillo,near_elevator1,corridor)", rng)
    s3 = until_success(m, s2, "push_button(armadillo,corridor,down)", rng)
    assert sorted(d for d in doors if s3[d]) == sorted(
        [key(m, "door_is_open", "near_elevator1"), key(m, "door_is_open", "corridor")]
    )


def test_goal_is_terminal_and_paid_once(model):
    rng = np.random.default_rng(7)
    s = _achieve_cases(model)[3][1]  # holding the can in the auditorium
    s = until_success(model, s, "place_unknown(armadillo,can,table3,auditorium)", rng)
    assert s[key(model, "object_at", "can", "auditorium")]
    back = act(model, "robot_navigation(armadillo,auditorium,near_elevator1)")
    rewards = Counter()
    for _ in range(200):
        s2, o, r, done = step(model, s, back, rng)
        ok = obs_value(model, o, "obsrv_robot_navigation") == "success"
        assert done == ok
        rewards[r] += 1
    assert set(rewards) == {-120.0, -120.0 + 1400.0}


def test_invalid_action(model):
    s = world(model, 1)
    pick = act(model, "pick_unknown(armadillo,can,corridor)")  # the robot is not there
    s2, o, r, done = step(model, s, pick, np.random.default_rng(0))
    assert s2 == s and o == INVALID and r == -3400 and not done


def test_default_invalid_penalty_of_the_paper_folder():
    if not REF.is_dir():
        pytest.skip("reference PLP files not present")
    m = read_plp_folder(ICAPS)
    s = world(m, 2)
    a = act(m, "sense_object(armadillo,can,corridor)")
    assert step(m, s, a, np.random.default_rng(0))[1:] == (INVALID, -400.0, False)
