"""The fully observable value estimate: exploration and value iteration on ARMadillo."""

import numpy as np
import pytest

from rospomdp.belief import ParticleBelief
from rospomdp.compile import compile_model
from rospomdp.compile.rng import seed_stream
from rospomdp.io.loader import load_model
from rospomdp.solvers.mdp import MDPValue


@pytest.fixture(scope="module")
def armadillo():
    return compile_model(load_model("examples/armadillo"))


def test_values_bound_the_known_optimum(armadillo):
    b = ParticleBelief.from_initial(armadillo, 200, seed_stream(1))
    m = MDPValue.build(armadillo, b.particles, seed_stream(2))
    assert m is not None and m.residual < 1e-3
    worlds = np.unique(b.particles, axis=0)
    values = sorted(m.value(w) for w in worlds)
    # knowing where the can is beats the exact POMDP optimum of each world (+291 / -403), but
    # a seeing robot still pays the trip: below 1400 - 6 * 100
    assert 291 < values[1] < 1400 - 600
    assert -403 < values[0] < values[1]
    # every explored state has a finite value, unexplored ones give NaN
    assert np.isfinite(m.values).all()
    weird = worlds[0].copy()
    weird[:] = 1
    assert np.isnan(m.value(weird))


def test_refuses_when_too_many_states(armadillo):
    b = ParticleBelief.from_initial(armadillo, 20, seed_stream(1))
    assert MDPValue.build(armadillo, b.particles, seed_stream(2), max_states=10) is None


def test_value_iteration_on_a_two_state_chain():
    from rospomdp.solvers.mdp import value_iteration

    # state 0 --a0 (r=1)--> state 1 (p 1); state 1 --a0 (r=0)--> terminal
    edges = np.array([[0, 0, 1, 10], [1, 0, -1, 10]], np.int64)
    ersum = np.array([10.0, 0.0])
    v, it, res = value_iteration(2, edges, ersum, 0.9, 1e-9, 100)
    assert v[1] == pytest.approx(0.0) and v[0] == pytest.approx(1.0)
