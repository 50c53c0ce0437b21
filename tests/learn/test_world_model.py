"""Worlds that differ from the model: the world follows the true model's probabilities and
runtimes, incompatible true models are refused."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from rospomdp.execution.executor import ActionCall
from rospomdp.execution.session import compile_path
from rospomdp.execution.world import SimulatedWorld, WorldModelError, WorldSpec

from .small_model import TRUTH, write_model


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("world")
    return compile_path(write_model(root / "model")), write_model(root / "true", **TRUTH), root


def test_world_follows_the_true_model(models):
    compiled, true, _root = models
    n, succ, durations, fails = 1500, 0, [], []
    for seed in range(n):
        w = SimulatedWorld(compiled, seed, WorldSpec(None, str(true)))
        out = w.execute(ActionCall("move", ("r", "a", "b")))
        if out.observation == "success":
            succ += 1
            durations.append(out.duration)
        else:
            fails.append(out.duration)
    # move succeeds with the true 0.6, not the model's 0.8
    assert stats.binomtest(succ, n, TRUTH["move"]).pvalue > 0.001
    # durations: gamma(k=4, scale 1.5) on success, exponential(rate 0.25) on failure
    assert stats.kstest(durations, stats.gamma(TRUTH["k"], scale=TRUTH["theta"]).cdf).pvalue > 0.001
    assert stats.kstest(fails, stats.expon(scale=1 / TRUTH["rate"]).cdf).pvalue > 0.001


def test_own_world_samples_the_model_runtimes_and_option(models):
    compiled, _true, _root = models
    w = SimulatedWorld(compiled, 3, 2)
    assert w.spec == WorldSpec(2, None) and w.true is compiled
    names = [
        compiled.model.grounding.key_name(compiled.model, k)
        for k in compiled.model.grounding.state.keys
    ]
    assert w.state[names.index("item_at(b)")] == 1
    d = w.execute(ActionCall("grab", ("r", "b"))).duration  # invalid: robot at a
    assert d == 0.0
    d = w.execute(ActionCall("look", ("r", "a"))).duration
    assert d >= 0.0


def test_incompatible_true_model_is_refused(models, tmp_path):
    compiled, _true, root = models
    other = write_model(tmp_path / "other")
    text = (other / "grab.xml").read_text().replace('action_cost="1"', 'action_cost="5"')
    (other / "grab.xml").write_text(text)
    with pytest.raises(WorldModelError, match="reward differs"):
        SimulatedWorld(compiled, 0, WorldSpec(None, str(other)))
    (other / "grab.xml").unlink()
    with pytest.raises(WorldModelError, match="actions differ"):
        SimulatedWorld(compiled, 0, WorldSpec(None, str(other)))


def test_world_spec_round_trips_through_json(models):
    import json

    spec = WorldSpec(1, "x/y")
    assert WorldSpec.of(json.loads(json.dumps(spec))) == spec
    assert WorldSpec.of(None) == WorldSpec() and WorldSpec.of(2).option == 2
    assert np.isfinite(1.0)
