"""Maintain and Detect PLPs as actions: lowering semantics (sampled with the reference
interpreter and checked with chi-square), refusals, the compiled simulator against the
interpreter, and examples/patrol reaching its goal."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chisquare

from rospomdp.compile import compile_model
from rospomdp.errors import ModelError
from rospomdp.io.plp import read_plp_folder, read_plp_folder_full
from rospomdp.model import interpreter as interp
from rospomdp.model.pomdp import Model
from tests.compile.harness import compare_init, differential, reachable_states
from tests.io.plp.conftest import ROOT, Folder

PATROL = ROOT / "examples/patrol"
N = 4000
ALPHA = 1e-4


@pytest.fixture
def patrol(tmp_path: Path) -> Folder:
    """An editable copy of examples/patrol."""
    return Folder(PATROL, tmp_path / "patrol")


def state(model: Model, **true: list[tuple[str, ...]]) -> dict:
    """The default state with the listed ground fluents true."""
    s = interp.default_state(model)
    for fluent, rows in true.items():
        for args in rows:
            s[interp._key(model, fluent, args)] = True
    return s


def action(model: Model, name: str):  # type: ignore[no-untyped-def]
    return next(a for a in model.grounding.actions if a.name == name)


def outcomes(model: Model, s: dict, name: str, watch: list[tuple[str, tuple[str, ...]]]) -> Counter:
    """N seeded steps of ``name`` from ``s``: counts of (observation symbol, watched values)."""
    a = action(model, name)
    keys = [interp._key(model, f, args) for f, args in watch]
    okeys = model.grounding.observ.keys
    obs_fluent = model.actions[a.schema].observes[0]  # type: ignore[index]
    oi = okeys.index((obs_fluent, ()))
    symbols = model.types[model.fluents[obs_fluent].range].objects
    rng = np.random.default_rng(5)
    out: Counter = Counter()
    for _ in range(N):
        nxt, obs, _, _ = interp.step(model, s, a, rng)
        assert obs != interp.INVALID
        out[(symbols[int(obs[oi])], *(bool(nxt[k]) for k in keys))] += 1
    return out


def assert_frequencies(counts: Counter, expected: dict) -> None:
    assert set(counts) <= set(expected), f"unexpected outcomes {set(counts) - set(expected)}"
    keys = list(expected)
    f_obs = [counts[k] for k in keys]
    f_exp = [expected[k] * N for k in keys]
    p = chisquare(f_obs, f_exp).pvalue
    assert p > ALPHA, f"{counts} vs {expected}: p={p:.2e}"


# ----------------------------------------------------------------------------- lowering
def test_actions_kinds_and_observations():
    m = read_plp_folder(PATROL)
    assert dict(m.actions["guard"].meta)["plp"] == "maintain"
    assert dict(m.actions["detect_intruder"].meta)["plp"] == "detect"
    assert m.types["obs_guard"].objects == ("failure", "success")
    assert m.types["obs_detect_intruder"].objects == ("not_detected", "detected")
    assert m.actions["guard"].observes == ("obsrv_guard",)


def test_maintain_success_establishes_condition_and_termination_failure_modes_split():
    """guard: success 0.85 -> secured, handed_over; failure: mode 1 (0.10) loses localization,
    mode 2 (0.05, a description) changes nothing; the observation reports success/failure."""
    m = read_plp_folder(PATROL)
    s = state(m, near=[("rover", "hall")], localized=[("rover",)], intruder_at=[("hall",)])
    watch = [("secured", ("hall",)), ("handed_over", ("hall",)), ("localized", ("rover",))]
    c = outcomes(m, s, "guard(rover,hall)", watch)
    assert_frequencies(
        c,
        {
            ("success", True, True, True): 0.85,
            ("failure", False, False, False): 0.10,
            ("failure", False, False, True): 0.05,
        },
    )
    # an empty room: the conditional success probability is 0, failures split 2:1
    empty = state(m, near=[("rover", "lab")], localized=[("rover",)], intruder_at=[("hall",)])
    c = outcomes(m, empty, "guard(rover,lab)", [("secured", ("lab",)), ("localized", ("rover",))])
    assert_frequencies(c, {("failure", False, False): 2 / 3, ("failure", False, True): 1 / 3})
    # the other room is untouched
    a = action(m, "guard(rover,hall)")
    nxt, *_ = interp.step(m, s, a, np.random.default_rng(1))
    assert not nxt[interp._key(m, "secured", ("lab",))]


def test_maintain_initially_true_is_a_precondition(patrol: Folder):
    m = read_plp_folder(patrol.path)
    s = state(m, near=[("rover", "hall")], localized=[("rover",)])
    assert interp.is_legal(m, s, action(m, "guard(rover,hall)"))  # initially_false: no need
    patrol.edit("guard.xml", "<initially_false/>", "<initially_true/>")
    m = read_plp_folder(patrol.path)
    assert not interp.is_legal(m, s, action(m, "guard(rover,hall)"))
    s2 = state(m, near=[("rover", "hall")], localized=[("rover",)], secured=[("hall",)])
    assert interp.is_legal(m, s2, action(m, "guard(rover,hall)"))


def test_maintain_single_failure_termination_is_established(patrol: Folder):
    """Without failure modes, the one failure termination condition holds after a failure."""
    start = patrol.edit("guard.xml", "<failure_modes>", "<general_failure_probability>")
    text = (patrol.path / "guard.xml").read_text()
    end = text.index("</failure_modes>")
    body_start = text.index("<general_failure_probability>") + len("<general_failure_probability>")
    text = (
        text[:body_start]
        + '<probability value="0.15"/></general_failure_probability>'
        + text[end + len("</failure_modes>") :]
    )
    text = text.replace('<time_exception value="120"/>', "")
    (patrol.path / "guard.xml").write_text(text)
    assert start > 0
    m = read_plp_folder(patrol.path)
    s = state(m, near=[("rover", "lab")], localized=[("rover",)], intruder_at=[("lab",)])
    c = outcomes(m, s, "guard(rover,lab)", [("secured", ("lab",)), ("localized", ("rover",))])
    assert_frequencies(c, {("success", True, True): 0.85, ("failure", False, False): 0.15})


def test_maintain_success_from_failure_modes_alone(patrol: Folder):
    text = (patrol.path / "guard.xml").read_text()
    a = text.index("<success_probability>")
    b = text.index("</success_probability>") + len("</success_probability>")
    (patrol.path / "guard.xml").write_text(text[:a] + text[b:])
    m = read_plp_folder(patrol.path)
    s = state(m, near=[("rover", "hall")], localized=[("rover",)])  # no intruder: no matter
    c = outcomes(m, s, "guard(rover,hall)", [("localized", ("rover",))])
    assert_frequencies(
        c, {("success", True): 0.85, ("failure", False): 0.10, ("failure", True): 0.05}
    )


def test_detect_true_and_false_positives():
    m = read_plp_folder(PATROL)
    here = state(m, near=[("rover", "hall")], localized=[("rover",)], intruder_at=[("hall",)])
    away = state(m, near=[("rover", "hall")], localized=[("rover",)], intruder_at=[("lab",)])
    watch = [("intruder_at", ("hall",))]
    c = outcomes(m, here, "detect_intruder(rover,hall)", watch)
    assert_frequencies(c, {("detected", True): 0.9, ("not_detected", True): 0.1})
    c = outcomes(m, away, "detect_intruder(rover,hall)", watch)
    assert_frequencies(c, {("detected", False): 0.1, ("not_detected", False): 0.9})


def test_detect_single_probability_has_no_false_positives(patrol: Folder):
    text = (patrol.path / "detect_intruder.xml").read_text()
    a = text.index("<success_prob_given_condition>")
    b = text.index("</success_prob_given_condition>")
    text = text[:a] + '<success_prob_given_condition><probability value="0.7"/>' + text[b:]
    (patrol.path / "detect_intruder.xml").write_text(text)
    m = read_plp_folder(patrol.path)
    here = state(m, near=[("rover", "lab")], localized=[("rover",)], intruder_at=[("lab",)])
    away = state(m, near=[("rover", "lab")], localized=[("rover",)], intruder_at=[("hall",)])
    assert_frequencies(
        outcomes(m, here, "detect_intruder(rover,lab)", []),
        {("detected",): 0.7, ("not_detected",): 0.3},
    )
    assert outcomes(m, away, "detect_intruder(rover,lab)", []) == Counter({("not_detected",): N})


def test_notes_no_longer_call_them_documentation():
    folder = read_plp_folder_full(PATROL)
    assert not any("documentation only" in n for n in folder.notes)
    assert any("<failure_termination_conditions> is documentation" in n for n in folder.notes)


# ----------------------------------------------------------------------------- refusals
def refused(folder: Folder, match: str) -> ModelError:
    with pytest.raises(ModelError, match=match) as e:
        read_plp_folder(folder.path)
    return e.value


def test_maintained_condition_must_be_literals(patrol: Folder):
    line = patrol.edit(
        "guard.xml",
        '    <predicate_condition name="secured"><field value="?room"/></predicate_condition>\n'
        "    <initially_false/>",
        '    <OR><predicate_condition name="secured"><field value="?room"/></predicate_condition>'
        '<predicate_condition name="handed_over"><field value="?room"/></predicate_condition>'
        "</OR>\n    <initially_false/>",
    )
    e = refused(patrol, "must be a state variable, its negation, or an AND of those")
    assert e.src is not None and e.src.line == line and "guard.xml" in str(e)


def test_maintained_constant_is_refused(patrol: Folder):
    patrol.edit(
        "guard.xml",
        '<predicate_condition name="secured"><field value="?room"/></predicate_condition>\n'
        "    <initially_false/>",
        '<predicate_condition name="connected"><field value="?room"/><field value="?room"/>'
        "</predicate_condition>\n    <initially_false/>",
    )
    refused(patrol, "names the constant 'connected'")


def test_several_failure_terminations_need_failure_modes(patrol: Folder):
    text = (patrol.path / "guard.xml").read_text()
    a, b = text.index("<failure_modes>"), text.index("</failure_modes>") + len("</failure_modes>")
    text = text[:a] + text[b:]
    text = text.replace(
        '<time_exception value="120"/>',
        '<predicate_condition name="handed_over"><field value="?room"/></predicate_condition>',
    )
    (patrol.path / "guard.xml").write_text(text)
    e = refused(patrol, "2 failure termination conditions and no failure mode")
    assert "add <failure_modes>" in str(e)


def test_conditional_failure_mode_probability_is_refused(patrol: Folder):
    patrol.edit(
        "guard.xml",
        '      <probability value="0.1"/>',
        '      <conditional_probability><predicate_condition name="secured"><field value="?room"/>'
        '</predicate_condition><probability value="0.1"/></conditional_probability>',
    )
    refused(patrol, "a conditional probability cannot be modelled here")


def test_detect_needs_a_goal_and_probability(patrol: Folder):
    text = (patrol.path / "detect_intruder.xml").read_text()
    a = text.index("<success_prob_given_condition>")
    b = text.index("</success_prob_given_condition>") + len("</success_prob_given_condition>")
    (patrol.path / "detect_intruder.xml").write_text(text[:a] + text[b:])
    refused(patrol, "has no <success_prob_given_condition>")


def test_detect_goal_with_unknown_variable(patrol: Folder):
    patrol.edit(
        "detect_intruder.xml",
        '<detection_goal>\n    <predicate_condition name="intruder_at"><field value="?room"/>',
        '<detection_goal>\n    <predicate_condition name="intruder_at"><field value="?rom"/>',
    )
    refused(patrol, r"\?rom, which is not a parameter of 'detect_intruder'")


# ----------------------------------------------------------------------------- compiled
@pytest.fixture(scope="module")
def compiled(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    return compile_model(read_plp_folder(PATROL), cache_dir=tmp_path_factory.mktemp("patrol"))


def test_compiled_agrees_with_interpreter(compiled):  # type: ignore[no-untyped-def]
    p = compare_init(compiled, 3000, seed=2)
    assert p is not None and p > 1e-4
    states = reachable_states(compiled.model, n_walks=30, depth=12, seed=9)
    assert len(states) > 10
    fails, n_tests = differential(compiled, states[:14], pairs_per_state=3, n=1500, seed=3)
    assert n_tests > 30 and fails == []


def test_compiled_guard_and_detect_symbols(compiled):  # type: ignore[no-untyped-def]
    g = compiled.action_index("guard(rover,hall)")
    d = compiled.action_index("detect_intruder(rover,lab)")
    assert compiled.observation_symbols(g) == ["failure", "success"]
    assert compiled.observation_symbols(d) == ["not_detected", "detected"]


# ----------------------------------------------------------------------------- planning
def test_patrol_reaches_its_goal(compiled):  # type: ignore[no-untyped-def]
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import run_one
    from rospomdp.solvers.base import SolverConfig

    scfg = SolverConfig(sims_per_move=1000, time_per_move=None, seed=1)
    results = [run_one(compiled, "pomcp", scfg, EpisodeConfig(seed=s)) for s in range(6)]
    assert all(r.reached_goal for r in results), [(r.reason, r.steps) for r in results]
    used = {rec.action.split("(")[0] for r in results for rec in r.records}
    assert {"guard", "detect_intruder"} <= used
