"""The compiled ARMadillo model (PLP reader) against the reference interpreter."""

from pathlib import Path

import numpy as np
import pytest

from rospomdp.compile import compile_model
from rospomdp.errors import ModelError
from tests.compile.harness import check_legal, compare_init, compare_pair, reachable_states

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "armadillo"


@pytest.fixture(scope="module")
def arm(cache_dir):
    from rospomdp.io.plp import read_plp_folder

    return compile_model(read_plp_folder(EXAMPLE), cache_dir=cache_dir)


@pytest.fixture(scope="module")
def arm_states(arm):
    return reachable_states(arm.model, n_walks=30, depth=15, seed=21)


def test_shape_and_symbols(arm):
    assert arm.state_size == 107 and arm.n_actions == len(arm.model.grounding.actions)
    nav = arm.action_index("robot_navigation(armadillo,near_elevator1,corridor)")
    sense = arm.action_index("sense_object(armadillo,can,corridor)")
    assert arm.observation_symbols(nav) == ["failure", "success"]
    assert arm.observation_symbols(sense) == ["failure", "observed_false", "observed_true"]
    for a in (nav, sense):
        for i, sym in enumerate(arm.observation_symbols(a)):
            assert arm.obs_id(a, sym) == i and arm.obs_symbol(a, i) == sym
    assert arm.obs_symbol(nav, -1) == "invalid" and arm.obs_id(sense, "invalid") == -1
    # what robots send: other spellings, and ROS-POMDP's numeric codes (0 failed, 1, 2)
    assert arm.obs_id(sense, "Observed true") == arm.obs_id(sense, "2") == 2
    assert arm.obs_id(nav, "SUCCESS") == arm.obs_id(nav, "1") == 1
    assert arm.obs_id(nav, "invalid action") == -1
    with pytest.raises(ModelError, match="did you mean 'success'"):
        arm.obs_id(nav, "sucess")
    assert arm.invalid_penalty == -3400.0 and arm.horizon == 15 and arm.discount == 0.99


def test_legal_agrees_exactly(arm, arm_states):
    assert len(arm_states) > 30
    assert check_legal(arm, arm_states[:40]) == []


def test_init_matches(arm):
    p = compare_init(arm, 3000, seed=2)
    assert p is not None and p > 1e-4


@pytest.mark.slow
def test_step_distributions_match(arm, arm_states):
    """One pair per action schema (two for sense) plus two invalid pairs, 1500 draws each."""
    rng = np.random.default_rng(4)
    by_schema: dict[str, list[tuple[np.ndarray, int]]] = {}
    illegal = []
    for s in arm_states:
        for a in range(arm.n_actions):
            if arm.legal(s, a):
                by_schema.setdefault(arm.ground_actions[a].schema, []).append((s, a))
            elif len(illegal) < 200:
                illegal.append((s, a))
    assert set(by_schema) == set(arm.model.actions)
    pairs = []
    for schema in sorted(by_schema):
        cand = by_schema[schema]
        k = 2 if schema == "sense_object" else 1
        pairs += [cand[i] for i in rng.choice(len(cand), min(k, len(cand)), replace=False)]
    pairs += [illegal[i] for i in rng.choice(len(illegal), 2, replace=False)]
    reports = [compare_pair(arm, s, a, 1500, seed=100 + k) for k, (s, a) in enumerate(pairs)]
    n_tests = sum(len(r.pvalues) for r in reports)
    assert n_tests >= 15
    fails = [
        (arm.action_names[r.action], k, p)
        for r in reports
        for k, p in r.pvalues.items()
        if p < 1e-3 / n_tests
    ]
    assert fails == []
