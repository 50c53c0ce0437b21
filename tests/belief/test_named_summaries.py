"""A belief over a real compiled model reads by ground fluent name, and its summaries are
numbers and short lines (what a notebook shows)."""

from __future__ import annotations

import pytest

from rospomdp.belief import ParticleBelief
from rospomdp.compile import compile_model
from rospomdp.errors import ModelError, RospomdpError
from rospomdp.io.loader import load_model
from tests.io.rddl.helpers import GOAL_LESS

CAN_CORRIDOR = "object_at(can,corridor)"
CAN_OUTSIDE = "object_at(can,outside_lab211)"


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    model = load_model("examples/armadillo")
    return compile_model(model, cache_dir=tmp_path_factory.mktemp("compiled"))


def test_marginal_table_uses_fluent_names(compiled):
    b = ParticleBelief.from_initial(compiled, 400, 3)
    table = b.marginal_table()
    assert "s[0]" not in table and CAN_CORRIDOR in table
    assert table[CAN_CORRIDOR] + table[CAN_OUTSIDE] == pytest.approx(1.0)
    assert 0.5 < table[CAN_CORRIDOR] < 0.7  # the prior: 0.6 / 0.4
    assert b.probability(CAN_CORRIDOR) == table[CAN_CORRIDOR]
    assert set(b.uncertain()) == {CAN_CORRIDOR, CAN_OUTSIDE}


def test_goal_probability_is_a_number(compiled):
    b = ParticleBelief.from_initial(compiled, 80, 0)
    p = b.goal_probability()
    assert isinstance(p, float) and p == 0.0  # nothing is delivered at the start


def test_most_likely_worlds_and_distribution_by_name(compiled):
    b = ParticleBelief.from_initial(compiled, 500, 1)
    worlds = b.most_likely_worlds(top=2)
    assert [set(w) for w, _ in worlds] == [{CAN_CORRIDOR, CAN_OUTSIDE}] * 2
    (w1, p1), (w2, p2) = worlds
    assert w1[CAN_CORRIDOR] is True and w2[CAN_OUTSIDE] is True and p1 > p2
    assert p1 + p2 == pytest.approx(1.0)
    assert b.distribution(CAN_CORRIDOR) == {False: pytest.approx(p2), True: pytest.approx(p1)}


def test_unknown_fluent_name_suggests_the_right_one(compiled):
    b = ParticleBelief.from_initial(compiled, 10, 0)
    with pytest.raises(ModelError, match=r"did you mean 'object_at\(can,corridor\)'"):
        b.probability("object_at(can,coridor)")


def test_update_by_names_with_the_belief_s_own_stream(compiled):
    """Names in, same result as ids in; the default stream makes two seeded beliefs agree."""
    sense = "sense_object(armadillo,can,corridor)"
    a = compiled.action_index("robot_navigation(armadillo,near_elevator1,corridor)")
    runs = []
    for _ in range(2):
        b = ParticleBelief.from_initial(compiled, 200, 5)
        b.update(a, compiled.obs_id(a, "success"))
        b.update(sense, "observed_true")
        runs.append(b.particles.copy())
    assert (runs[0] == runs[1]).all()
    assert b.probability(CAN_CORRIDOR) > 0.6  # seeing it there raises the belief


def test_reprs_are_one_short_line(compiled):
    b = ParticleBelief.from_initial(compiled, 80, 0)
    text = repr(b)
    assert text.startswith("ParticleBelief(80 particles, 2 distinct states;")
    assert CAN_CORRIDOR in text and "P(goal)=0.00" in text and "\n" not in text
    for obj in (compiled, compiled.model):
        text = repr(obj)
        assert "\n" not in text and len(text) < 300 and "environment_armadillo" in text
    assert "307 actions" in repr(compiled) and "307 ground actions" in repr(compiled.model)


def test_goal_less_model_says_so(tmp_path):
    (tmp_path / "m.rddl").write_text(GOAL_LESS)
    c = compile_model(load_model(tmp_path), cache_dir=tmp_path / "cache")
    with pytest.raises(RospomdpError, match="has no goal"):
        ParticleBelief.from_initial(c, 10, 0).goal_probability()
    assert "P(goal)" not in repr(ParticleBelief.from_initial(c, 10, 0))
