"""Lowering constructs the ARMadillo files do not use: the action-named conditional_effect
idiom, forall_effect, conditional success probabilities, unobservable success, Bernoulli
initial facts and effect conditions."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from scipy.stats import chisquare

from rospomdp.errors import ModelError
from rospomdp.io.plp import read_plp_folder
from rospomdp.model.check import find_faults
from rospomdp.model.expr import to_text
from rospomdp.model.interpreter import initial_worlds, sample_initial_state, step
from tests.io.plp.conftest import Folder

PUSH_EFFECT = (
    '<predicate_effect name="door_is_open" effecting_upon="success">\n'
    '      <field value="?near_elevator"/>\n    </predicate_effect>'
)


def key(m, fluent, *objs):
    f = m.fluents[fluent]
    return fluent, tuple(m.types[t].index(o) for t, o in zip(f.params, objs, strict=True))


def act(m, name):
    return m.grounding.actions[m.grounding.action_index(name)]


def start(m):
    return dict(initial_worlds(m)[0][1])


def test_action_named_idiom_by_position_and_by_name(ours: Folder):
    # by position (same arity): ?a/?b/?c name the parameters in order
    ours.edit(
        "push_button.xml",
        PUSH_EFFECT,
        '<conditional_effect effecting_upon="success"><predicate_condition name="push_button">'
        '<field value="?a"/><field value="?b"/><field value="?c"/></predicate_condition>'
        '<predicate_effect name="door_is_open"><field value="?b"/></predicate_effect>'
        "</conditional_effect>",
    )
    m1 = read_plp_folder(ours.path)
    # by name (other arity, other name, as the paper's push_elv_button): ?near_elevator binds
    ours.edit(
        "push_button.xml",
        '<predicate_condition name="push_button">'
        '<field value="?a"/><field value="?b"/><field value="?c"/></predicate_condition>'
        '<predicate_effect name="door_is_open"><field value="?b"/></predicate_effect>',
        '<exists_condition><param name=""/><predicate_condition name="push_elv_button">'
        '<field value="?robot"/><field value="?elevator"/><field value="?floor"/>'
        '<field value="?button"/></predicate_condition></exists_condition>'
        '<predicate_effect name="door_is_open"><field value="?near_elevator"/>'
        "</predicate_effect>",
    )
    m2 = read_plp_folder(ours.path)
    assert m1.fluents["door_is_open"].cpf == m2.fluents["door_is_open"].cpf
    assert find_faults(m2) == []


def test_idiom_unbound_name_is_refused(ours: Folder):
    line = ours.edit(
        "push_button.xml",
        PUSH_EFFECT,
        '<conditional_effect effecting_upon="success"><predicate_condition name="press">'
        '<field value="?robot"/><field value="?elevator"/></predicate_condition>\n'
        '<predicate_effect name="door_is_open"><field value="?elevator"/></predicate_effect>'
        "</conditional_effect>",
    )
    with pytest.raises(ModelError) as e:
        read_plp_folder(ours.path)
    assert f"push_button.xml:{line + 1}:" in str(e.value)
    assert "?elevator, which is not bound" in str(e.value)


def test_idiom_argument_order_type_checked(ours: Folder):
    ours.edit(
        "push_button.xml",
        PUSH_EFFECT,
        '<conditional_effect><predicate_condition name="push_button">'
        '<field value="?button"/><field value="?near_elevator"/><field value="?robot"/>'
        '</predicate_condition><predicate_effect name="door_is_open">'
        '<field value="?near_elevator"/></predicate_effect></conditional_effect>',
    )
    with pytest.raises(ModelError, match="is \\?button, a 'outer_elv_button', but parameter 1"):
        read_plp_folder(ours.path)


def test_forall_effect(ours: Folder):
    # pushing the button closes every other door first, then opens its own
    ours.edit(
        "push_button.xml",
        PUSH_EFFECT,
        PUSH_EFFECT.replace('effecting_upon="success"', 'effecting_upon="success"')
        + '\n<forall_effect effecting_upon="failure"><param name="?l"/><not_effect>'
        '<predicate_effect name="door_is_open"><field value="?l"/></predicate_effect>'
        "</not_effect></forall_effect>",
    )
    m = read_plp_folder(ours.path)
    assert find_faults(m) == []
    rng = np.random.default_rng(3)
    s = start(m)
    push = act(m, "push_button(armadillo,near_elevator1,up)")
    door = key(m, "door_is_open", "near_elevator1")
    s[key(m, "door_is_open", "corridor")] = True
    outcomes = set()
    for _ in range(200):
        s2, o, _, _ = step(m, s, push, rng)
        opened = s2[door]
        others = [s2[key(m, "door_is_open", loc)] for loc in ("corridor", "lab211")]
        outcomes.add((opened, tuple(others)))
    # success: own door opens, corridor's stays; failure: every door closes
    assert outcomes == {(True, (True, False)), (False, (False, False))}


def test_conditional_success_probability(ours: Folder):
    ours.edit(
        "robot_navigation.xml",
        '<success_probability><probability value="0.93"/></success_probability>',
        "<success_probability>"
        '<conditional_probability><predicate_condition name="connected"><field value="?location1"/>'
        '<field value="?location2"/></predicate_condition><probability value="1"/>'
        "</conditional_probability>"
        '<conditional_probability><not_condition><predicate_condition name="connected">'
        '<field value="?location1"/><field value="?location2"/></predicate_condition>'
        '</not_condition><probability value="0"/></conditional_probability>'
        "</success_probability>",
    )
    m = read_plp_folder(ours.path)
    assert find_faults(m) == []
    rng = np.random.default_rng(1)
    s = start(m)
    listed = act(m, "robot_navigation(armadillo,near_elevator1,corridor)")  # listed this way
    reverse = act(m, "robot_navigation(armadillo,near_elevator1,open_area)")  # listed reversed
    assert all(
        step(m, s, listed, rng)[0][key(m, "near", "armadillo", "corridor")] for _ in range(30)
    )
    assert not any(
        step(m, s, reverse, rng)[0][key(m, "near", "armadillo", "open_area")] for _ in range(30)
    )


def test_success_not_observable(ours: Folder):
    ours.edit(
        "push_button.xml",
        'is_action_success_observable="true"',
        'is_action_success_observable="false"',
    )
    m = read_plp_folder(ours.path)
    assert m.actions["push_button"].observes == ()
    assert "obsrv_push_button" not in m.fluents and "success_push_button" in m.fluents
    assert find_faults(m) == []


def test_bernoulli_initial_fact_and_unweighted_option(ours: Folder):
    ours.edit(
        "environment_armadillo.xml",
        '<state_variable_with_value>\n      <state_variable type="pickable">',
        '<state_variable_with_value probability_type="bernoulli" probability_parameters="0.25">'
        '\n      <state_variable type="pickable">',
    )
    ours.edit("environment_armadillo.xml", '<option weight="0.4">', "<option>")
    m = read_plp_folder(ours.path)
    (b,) = m.initial.bernoulli
    assert (b.fluent, b.args, b.p) == ("pickable", ("can",), 0.25)
    assert [round(o.weight, 12) for o in m.initial.choices[0].options] == [0.6, 0.4]
    assert len(initial_worlds(m)) == 4
    rng = np.random.default_rng(8)
    n = 2000
    c = Counter(sample_initial_state(m, rng)[key(m, "pickable", "can")] for _ in range(n))
    _, p = chisquare([c[True], c[False]], [0.25 * n, 0.75 * n])
    assert p > 1e-3


def test_bernoulli_sample_condition_in_effect(ours: Folder):
    ours.edit(
        "push_button.xml",
        PUSH_EFFECT,
        '<conditional_effect effecting_upon="always"><bernoulli_sample_condition>'
        '<probability value="0.5"/></bernoulli_sample_condition>'
        '<predicate_effect name="door_is_open"><field value="?near_elevator"/>'
        "</predicate_effect></conditional_effect>",
    )
    m = read_plp_folder(ours.path)
    rng = np.random.default_rng(4)
    s = start(m)
    push = act(m, "push_button(armadillo,near_elevator1,up)")
    n = 600
    opened = sum(
        step(m, s, push, rng)[0][key(m, "door_is_open", "near_elevator1")] for _ in range(n)
    )
    _, p = chisquare([opened, n - opened], [n / 2, n / 2])
    assert p > 1e-3


def test_bernoulli_condition_refused_in_precondition(ours: Folder):
    ours.edit(
        "push_button.xml",
        "<preconditions>",
        '<preconditions><bernoulli_sample_condition><probability value="0.5"/>'
        "</bernoulli_sample_condition>",
    )
    with pytest.raises(ModelError, match="only allowed in effect conditions"):
        read_plp_folder(ours.path)


def test_general_failure_probability(ours: Folder):
    ours.edit(
        "push_button.xml",
        '<success_probability><probability value="0.93"/></success_probability>',
        "",
    )
    ours.edit(
        "push_button.xml",
        "<failure_modes/>",
        '<general_failure_probability><probability value="0.25"/></general_failure_probability>',
    )
    m = read_plp_folder(ours.path)
    cpf = m.fluents["success_push_button"].cpf
    assert cpf is not None and "Bernoulli(0.75)" in to_text(cpf.expr)


def test_missing_success_probability(ours: Folder):
    ours.edit(
        "push_button.xml",
        '<success_probability><probability value="0.93"/></success_probability>',
        "",
    )
    with pytest.raises(ModelError, match="achieve PLP 'push_button' has no <success_probability>"):
        read_plp_folder(ours.path)
