"""The compiled model against the interpreter on RDDL models (global, action-dependent CPFs)."""

import pytest

from rospomdp.compile import compile_model
from tests.compile.harness import check_legal, differential, reachable_states

DOMAINS = ["sysadmin_pomdp", "elevators_pomdp"]


@pytest.mark.slow
@pytest.mark.parametrize("name", DOMAINS)
def test_rddl_domain_matches_interpreter(name, cache_dir):
    from rospomdp.io.rddl import read_rddl
    from rospomdp.io.rddl.corpus import problem

    cm = compile_model(read_rddl(problem(name).folder, 1), cache_dir=cache_dir)
    states = reachable_states(cm.model, n_walks=6, depth=8, seed=5)
    assert check_legal(cm, states[:10]) == []
    fails, n_tests = differential(cm, states[:3], pairs_per_state=1, n=1500, seed=9)
    assert n_tests >= 5
    assert fails == []
