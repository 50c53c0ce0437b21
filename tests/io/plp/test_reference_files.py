"""The reader reads every reference file unchanged: the paper's ARMadillo task, the toy RDDL
domain, and the 2016 PLP examples (as documents)."""

from __future__ import annotations

import math

import pytest

from rospomdp.io.plp import (
    read_document,
    read_documents,
    read_plp_file,
    read_plp_folder,
    read_plp_folder_full,
)
from rospomdp.io.plp.doc import (
    AchieveDoc,
    DetectDoc,
    GlueDoc,
    JunctionCond,
    MaintainDoc,
    ObserveDoc,
)
from rospomdp.model.check import find_faults
from rospomdp.model.interpreter import initial_worlds
from tests.io.plp.conftest import ICAPS, OURS, PLP_2016, TOY, needs_reference

pytestmark = needs_reference

CONNECTED = {
    ("open_area", "near_elevator1"), ("open_area", "auditorium"), ("open_area", "corridor"),
    ("open_area", "corner_area"), ("corner_area", "outside_lab211"),
    ("lab211", "outside_lab211"), ("corner_area", "auditorium"), ("corner_area", "corridor"),
    ("corner_area", "near_elevator1"), ("near_elevator1", "corridor"),
    ("near_elevator1", "auditorium"), ("corridor", "auditorium"),
    ("near_elevator1", "elevator1"),
}  # fmt: skip


@pytest.mark.parametrize("folder", [ICAPS, OURS], ids=["paper", "ours"])
def test_armadillo_model(folder):
    m = read_plp_folder(folder)
    assert find_faults(m) == []
    assert m.objects("discrete_location") == (
        "lab211", "outside_lab211", "auditorium", "corridor", "near_elevator1", "elevator1",
        "open_area", "corner_area",
    )  # fmt: skip
    assert set(m.actions) == {
        "robot_navigation",
        "sense_object",
        "pick_unknown",
        "place_unknown",
        "push_button",
    }
    assert m.horizon == 15 and m.discount == 0.99
    assert m.goal is not None and m.goal.reward == 1400
    g = m.grounding
    assert g.n_actions_unpruned == 360
    nav = {a.arg_names[1:] for a in g.actions if a.schema == "robot_navigation"}
    both_ways = CONNECTED | {(b, a) for a, b in CONNECTED}
    assert nav == both_ways and len(nav) == 26
    push = [a.arg_names for a in g.actions if a.schema == "push_button"]
    assert push == [("armadillo", "near_elevator1", "up")]
    assert len(g.actions) == 26 + 1 + 40 + 40 + 200
    worlds = initial_worlds(m)
    assert len(worlds) == 2
    can_at = {
        g.key_name(m, k): p
        for p, s in worlds
        for k, v in s.items()
        if v and k[0] == "object_at" and k[1][0] == m.types["obj"].index("can")
    }
    assert can_at == {"object_at(can,corridor)": 0.6, "object_at(can,outside_lab211)": 0.4}
    costs = {a.name: dict(a.meta)["cost"] for a in m.actions.values()}
    assert costs == {
        "robot_navigation": "120", "sense_object": "120", "pick_unknown": "100",
        "place_unknown": "100", "push_button": "160",
    }  # fmt: skip


def test_paper_and_ours_are_the_same_model():
    paper = read_plp_folder(ICAPS, invalid_penalty=-3400)
    ours = read_plp_folder(OURS)
    assert ours.invalid_penalty == -3400
    assert paper.content_hash == ours.content_hash


def test_paper_folder_notes():
    notes = read_plp_folder_full(ICAPS).notes
    text = "\n".join(notes)
    assert "<temporal> is documentation only" in text
    assert "max_concurrent_actions=3" in text
    assert "sense_object.xml:75" in text and "?can" in text and "?obj" in text


def test_toy_domain():
    m = read_plp_folder(TOY)
    assert find_faults(m) == []
    assert m.horizon == 10 and m.goal is not None and m.goal.reward == 400
    # the goal's free ?any_robot is existential
    assert m.goal.condition.op == "exists"  # type: ignore[attr-defined]
    # pick has action_cost -200: a reward of +200
    assert dict(m.actions["pick"].meta)["cost"] == "-200"
    # choice 0.95 / 0.03 / rest 0.02, and the bernoulli fact (0.5) is honoured
    (choice,) = m.initial.choices
    assert [round(o.weight, 12) for o in choice.options] == [0.95, 0.03, 0.02]
    (b,) = m.initial.bernoulli
    assert (b.fluent, b.args, b.p) == ("object_at", ("can2", "out_of_reach_warehouse"), 0.5)
    worlds = initial_worlds(m)
    assert len(worlds) == 6 and math.isclose(sum(p for p, _ in worlds), 1.0)
    # move_to_point's effects name ?from_location/?to_location: bound by position
    near = m.fluents["near"].cpf
    assert near is not None
    from rospomdp.model.expr import to_text

    text = to_text(near.expr)
    assert "move_to_point(?v1, ?v2, ?location2, ?floor)" in text  # from: set false
    assert "move_to_point(?v1, ?location1, ?v2, ?floor)" in text  # to: set true


def _all_2016():
    return sorted(PLP_2016.rglob("*.xml"))


@pytest.mark.parametrize("path", _all_2016(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_2016_examples_read_as_documents(path):
    d = read_document(path)
    if path.name.endswith("_glue.xml"):
        assert isinstance(d, GlueDoc) and d.locations
    else:
        assert read_plp_file(path).name == path.stem


def test_2016_document_contents():
    ex = PLP_2016 / "PLPs and Glues"
    walk = read_plp_file(ex / "walk_given_distance.xml")
    assert isinstance(walk, AchieveDoc)
    assert [v for _, v, _ in walk.success_probability.conditional] == [0.95, 0.0]  # type: ignore[union-attr]
    assert len(walk.failure_modes) == 2
    obs = read_plp_file(ex / "observe_gateway.xml")
    assert isinstance(obs, ObserveDoc)
    assert obs.goal_parameter is not None and obs.goal_parameter.name == "gateway_location"
    assert [v for _, v, _ in obs.failure_to_observe.conditional] == [1.0, 0.1]  # type: ignore[union-attr]
    assert obs.correct_observation is not None and obs.correct_observation.value == 0.95
    mnt = read_plp_file(ex / "maintain_direction_on_map.xml")
    assert isinstance(mnt, MaintainDoc) and mnt.initially_true
    assert mnt.maintained_condition is not None
    det = read_plp_file(ex / "detect_wall.xml")
    assert isinstance(det, DetectDoc) and det.result_parameter_name == "output"
    assert det.success_prob_given_condition.value == 0.95  # type: ignore[union-attr]
    gate = read_plp_file(PLP_2016 / "Code Generation (ROSPlan Middleware)/walk_through_gateway.xml")
    assert isinstance(gate, AchieveDoc)
    assert isinstance(gate.failure_modes[1].cond, JunctionCond)
    glue = read_document(ex / "walk_given_distance_glue.xml")
    assert isinstance(glue, GlueDoc)
    assert glue.imports[2] == ("cupinator_msgs.msg", ("WalkerCommand", "WalkerResult"))
    assert glue.locations[0][1:3] == ("/cupinator/walker/command", "WalkerCommand")


def test_2016_folder_reads_as_documents_only():
    env, docs, notes = read_documents(PLP_2016 / "PLPs and Glues")
    assert env is None and len(docs) == 8
    assert sum("documentation only" in n for n in notes) == 4  # the 4 glue files
