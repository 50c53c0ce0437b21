"""The compiled model against the reference interpreter: same distributions, same legality."""

import numpy as np
import pytest

from rospomdp.compile import compile_model
from tests.compile.harness import (
    check_legal,
    compare_init,
    compare_pair,
    differential,
    reachable_states,
)
from tests.compile.models import sink_model
from tests.model.toy import toy_model

MODELS = {"toy": toy_model, "sink": sink_model}


@pytest.fixture(scope="module", params=sorted(MODELS))
def compiled(request, cache_dir):
    return compile_model(MODELS[request.param](), cache_dir=cache_dir)


def test_legal_agrees_exactly(compiled):
    states = reachable_states(compiled.model, n_walks=40, depth=15, seed=11)
    assert len(states) >= 6
    assert check_legal(compiled, states) == []


def test_init_matches_interpreter(compiled):
    p = compare_init(compiled, 4000, seed=5)
    assert p is not None and p > 1e-4


def test_step_distributions_match(compiled):
    states = reachable_states(compiled.model, n_walks=12, depth=10, seed=3)[:6]
    fails, n_tests = differential(compiled, states, pairs_per_state=1, n=2000, seed=17)
    assert n_tests > 10
    assert fails == []


def test_differential_detects_a_wrong_probability(cache_dir):
    """The harness has power: a model compiled with ok ~ 0.7 instead of 0.8 is caught."""
    good = sink_model()
    bad = compile_model(sink_model(ok_p=0.7), cache_dir=cache_dir)
    # point the wrong compiled model at the right model's interpreter
    wrong = type(bad)(**{**bad.__dict__, "model": good})
    s = np.array(reachable_states(good, 1, 1, seed=0)[0])
    a = next(
        i for i, n in enumerate(wrong.action_names) if n.startswith("probe") and wrong.legal(s, i)
    )
    rep = compare_pair(wrong, s, a, 2000, seed=1)
    assert min(rep.pvalues.values()) < 1e-6
