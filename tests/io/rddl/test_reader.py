"""Reading RDDL: the IPPC POMDP domains, the ROS-POMDP toy RDDL, our tiny domain, pragmas."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rospomdp.io.loader import load_model
from rospomdp.io.rddl import read_rddl
from rospomdp.io.rddl.corpus import ippc_pomdp, problem
from rospomdp.model import interpreter as it
from rospomdp.model.check import check_model
from rospomdp.model.expr import TRUE, Fluent, Var, to_text
from tests.io.plp.conftest import needs_reference
from tests.io.rddl.helpers import DOMAIN, INSTANCE, TOY_CONVERTER, TOY_PROB, write


def test_corpus_has_12_domains_of_10_instances() -> None:
    probs = ippc_pomdp()
    assert len(probs) == 12
    assert all(len(p.instances) == 10 for p in probs)
    assert {"sysadmin_pomdp", "elevators_pomdp", "crossing_traffic_pomdp", "traffic_pomdp"} <= {
        p.name for p in probs
    }


@pytest.mark.parametrize("name", ["sysadmin", "elevators", "crossing_traffic"])
@pytest.mark.parametrize("k", [1, 5, 10])
def test_ippc_instances_read_and_check(name: str, k: int) -> None:
    p = problem(name)
    m = read_rddl(p.folder, k)
    check_model(m)
    g = m.grounding
    assert g.state.size > 0 and g.observ.size > 0
    assert m.horizon == 40 and m.discount == 1.0
    assert "noop" in m.actions and m.actions["noop"].params == ()
    assert all(a.observes is None for a in m.actions.values())
    # same as giving the instance file itself
    m2 = read_rddl(p.instances[k - 1])
    assert m2.grounding.state.keys == g.state.keys
    assert [a.name for a in m2.grounding.actions] == [a.name for a in g.actions]


def test_sysadmin_instance1_lowered_faithfully() -> None:
    p = problem("sysadmin")
    m = read_rddl(p.folder, 1)
    assert m.types["computer"].objects == tuple(f"c{i}" for i in range(1, 11))
    assert [a.name for a in m.grounding.actions] == [f"reboot(c{i})" for i in range(1, 11)] + [
        "noop"
    ]
    f = m.fluents["running"]
    assert f.kind == "state" and f.range == "bool" and f.cpf is not None
    assert m.fluents["running-obs"].kind == "observ"
    assert m.fluents["REBOOT-PROB"].kind == "nonfluent"
    assert m.nonfluent_values[("REBOOT-PROB", ())] == pytest.approx(0.02)
    # CONNECTED(c1, c7) = true is in instance1's non-fluents block
    text = p.instances[0].read_text()
    assert "CONNECTED(c1,c7)" in text.replace(" ", "")
    assert m.nonfluent_values[("CONNECTED", (0, 6))] is True
    assert all(a.precondition == TRUE for a in m.actions.values())
    assert m.initial.facts and all(a.fluent == "running" and a.value for a in m.initial.facts)


def test_elevators_legacy_constraint_splits_to_true_per_action() -> None:
    m = read_rddl(problem("elevators").folder, 1)
    g = m.grounding
    assert len(g.actions) == g.n_actions_unpruned  # nothing is pruned by the constraint
    s = it.sample_initial_state(m, np.random.default_rng(0))
    assert all(it.is_legal(m, s, a) for a in g.actions)


def test_loader_dispatches_to_rddl(tmp_path: Path) -> None:
    folder = write(tmp_path / "tiny")
    m = load_model(folder)
    assert m.name == "tiny_inst"


def test_tiny_domain(tmp_path: Path) -> None:
    m = read_rddl(write(tmp_path / "tiny"))
    check_model(m)
    assert m.types["grade"].enum and m.types["grade"].objects == ("low", "high")
    assert m.fluents["lvl"].range == "grade" and m.fluents["lvl"].default == 0
    assert m.nonfluent_values == {("P", ()): 0.6}
    poke = m.actions["poke"]
    assert poke.params == (("?b", "box"),)
    assert poke.precondition == it_not(Fluent("open", (Var("?b"),)))
    assert m.actions["noop"].precondition == TRUE
    assert m.horizon == 20 and m.discount == 0.9


def it_not(e):  # type: ignore[no-untyped-def]
    from rospomdp.model.expr import Op

    return Op("not", (e,))


def test_action_precondition_is_the_invalid_action_rule(tmp_path: Path) -> None:
    m = read_rddl(write(tmp_path / "tiny"), invalid_penalty=-7.0)
    s = it.sample_initial_state(m, np.random.default_rng(0))
    g = m.grounding
    poke_b2 = g.actions[g.action_index("poke(b2)")]  # b2 is open: precondition false
    nxt, obs, r, done = it.step(m, s, poke_b2, np.random.default_rng(1))
    assert obs == "invalid" and r == -7.0 and nxt == s and not done


@needs_reference  # the original ROS-POMDP files
def test_ros_pomdp_probabilistic_initial_state_folder() -> None:
    m = read_rddl(TOY_PROB)
    check_model(m)
    (choice,) = m.initial.choices
    assert [o.weight for o in choice.options] == pytest.approx([0.37, 0.4, 0.23])
    worlds = it.initial_worlds(m)
    assert sum(p for p, _ in worlds) == pytest.approx(1.0)
    # opt1: robot near the office, can in robot_lab (see init_state_domain.rddl)
    near_office = sum(p for p, s in worlds if s[("near", (0, 1))])
    assert near_office == pytest.approx(0.37)
    # the instance's own init-state (near hallway) is replaced by the sampled start
    assert all(not s[("near", (0, 2))] for _, s in worlds)
    # the main domain keeps its three action schemas and preconditions
    assert {"observe_can", "move_to_point", "pick", "noop"} == set(m.actions)
    assert "near" in to_text(m.actions["pick"].precondition)


@needs_reference  # the original ROS-POMDP files
def test_ros_pomdp_converter_output_reads() -> None:
    m = read_rddl(TOY_CONVERTER)
    check_model(m)
    (choice,) = m.initial.choices
    assert sorted(o.weight for o in choice.options) == pytest.approx([0.02, 0.03, 0.95])


@needs_reference  # the original ROS-POMDP files
def test_initial_state_sampling_matches_choice() -> None:
    from scipy.stats import chisquare

    m = read_rddl(TOY_PROB)
    rng = np.random.default_rng(5)
    n = 3000
    counts = [0, 0, 0]
    for _ in range(n):
        s = it.sample_initial_state(m, rng)
        if s[("near", (0, 1))]:
            counts[0] += 1
        elif s[("object_at", (0, 1))]:
            counts[1] += 1
        else:
            counts[2] += 1
    assert chisquare(counts, [0.37 * n, 0.4 * n, 0.23 * n]).pvalue > 1e-3


def test_pragmas_initial_belief(tmp_path: Path) -> None:
    inst = (
        INSTANCE
        + """
//@ invalid-penalty = -12.5;
//@ choice {
//@   0.25 "left" : open(b1) = true, lvl = @high;
//@   0.75 : open(b3) = true;
//@ };
//@ bernoulli 0.5 : open(b2);
"""
    )
    m = read_rddl(write(tmp_path / "t", instance=inst))
    check_model(m)
    assert m.invalid_penalty == -12.5
    (c,) = m.initial.choices
    assert [o.weight for o in c.options] == [0.25, 0.75]
    assert c.options[0].label == "left"
    assert c.options[0].assignments[1].value == 1  # @high is index 1
    (b,) = m.initial.bernoulli
    assert (b.fluent, b.args, b.p) == ("open", ("b2",), 0.5)
    assert c.src is not None and c.src.line is not None


def test_several_instances_need_a_choice(tmp_path: Path) -> None:
    from rospomdp.errors import ModelError

    folder = write(tmp_path / "t")
    (folder / "instance2.rddl").write_text(
        INSTANCE.replace("tiny_inst", "tiny_two").replace("tiny_nf", "tiny_nf2")
    )
    with pytest.raises(ModelError, match="2 instances found"):
        read_rddl(folder)
    assert read_rddl(folder, "tiny_two").name == "tiny_two"
    assert read_rddl(folder, "instance2").name == "tiny_two"
    with pytest.raises(ModelError, match="did you mean 'tiny_two'"):
        read_rddl(folder, "tiny_tw")


def test_domain_text_is_untouched_by_io() -> None:
    assert "Bernoulli(P)" in DOMAIN


@needs_reference  # the original ROS-POMDP files
def test_initial_state_folder_found_from_the_instance_file_too() -> None:
    m = read_rddl(TOY_PROB / "instance.rddl2")
    assert [o.weight for o in m.initial.choices[0].options] == pytest.approx([0.37, 0.4, 0.23])
    plain = read_rddl(TOY_PROB / "instance.rddl2", initial_state=False)
    assert plain.initial.choices == ()
    assert ("near", ("armadillo", "hallway"), True) in {
        (a.fluent, a.args, a.value) for a in plain.initial.facts
    }
