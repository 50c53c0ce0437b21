"""Learning the small model's probabilities and runtimes from episodes of a world that differs
from it: estimates near the truth, 95 % intervals that cover it, the output model."""

from __future__ import annotations

import numpy as np
import pytest

from rospomdp.execution.session import compile_path
from rospomdp.learn.api import learn, write_learned
from rospomdp.learn.outcomes import LearnError

from .episodes import run_episodes
from .small_model import TRUTH, write_model

NAMES = {
    "move.success_probability": TRUTH["move"],
    "grab.success_probability": TRUTH["grab"],
    "look.failure_to_observe_probability": TRUTH["fail"],
    "look.probability_given_observed_value": TRUTH["correct"],
}


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("small")
    model = write_model(root / "model")
    true = write_model(root / "true", **TRUTH)
    compiled = compile_path(model)
    return root, model, true, compiled


@pytest.fixture(scope="module")
def big_logs(setup):
    root, model, true, compiled = setup
    return run_episodes(compiled, str(true), range(300), root / "logs")


def test_estimates_near_truth_and_runtimes_refitted(setup, big_logs):
    _root, model, _true, _c = setup
    r = learn(model, big_logs, prior_strength=2)
    rows = {p["parameter"]: p for p in r.params}
    assert set(rows) == set(NAMES)
    for name, truth in NAMES.items():
        assert rows[name]["exercised"] and rows[name]["events"] > 100
        assert abs(rows[name]["new"] - truth) < 0.05, (name, rows[name])
    rt = {x["parameter"]: x for x in r.runtimes}
    expect = {
        "move.runtime_given_success.gamma.k-shape": TRUTH["k"],
        "move.runtime_given_success.gamma.alpha-shape": TRUTH["theta"],
        "move.runtime_given_failure.exp.lambda-rate": TRUTH["rate"],
        "look.runtime_given_success.normal.mean": TRUTH["mean"],
        "look.runtime_given_success.normal.variance": TRUTH["var"],
    }
    for name, truth in expect.items():
        assert abs(rt[name]["new"] - truth) / truth < 0.15, (name, rt[name])
        lo, hi = rt[name]["ci95"]
        assert lo <= rt[name]["new"] <= hi


def test_coverage_of_credible_intervals(setup):
    """Over repeated independent sets, the 95 % intervals cover the truth about 95 % of the
    time (a smaller version of the ARMadillo check)."""
    root, model, true, compiled = setup
    hits, total = 0, 0
    for k in range(12):
        logs = run_episodes(
            compiled, str(true), range(1000 + 40 * k, 1040 + 40 * k), root / f"c{k}"
        )
        r = learn(model, logs, prior_strength=2)
        for p in r.params:
            lo, hi = p["ci95"]
            hits += lo <= NAMES[p["parameter"]] <= hi
            total += 1
    assert total == 48
    # P(<= 40 of 48 | p = 0.95) < 1 %
    assert hits >= 41, f"{hits}/{total} intervals cover the truth"


def test_output_differs_only_in_learned_literals(setup, big_logs, tmp_path):
    _root, model, _true, _c = setup
    r = learn(model, big_logs[:50], prior_strength=2)
    out = tmp_path / "learned"
    written = write_learned(r, out)
    assert (out / "learn-report.json") in written
    for f in sorted(model.iterdir()):
        a, b = f.read_text(), (out / f.name).read_text()
        la, lb = a.split("\n"), b.split("\n")
        assert len(la) == len(lb)
        for x, y in zip(la, lb, strict=True):
            if x != y:  # only value="..." attributes of probabilities / runtime parameters
                import re

                strip = re.compile(r'value="[^"]*"')
                assert strip.sub('value=""', x) == strip.sub('value=""', y), (x, y)
    learned = learn(out, big_logs[:1], prior_strength=2, accepted_hashes={r.model_hash})
    assert learned.params  # the written model reads back and learns again
    m = compile_path(out).model
    assert m.fluents.keys() == compile_path(model).model.fluents.keys()
    with pytest.raises(LearnError, match="not empty"):
        write_learned(r, out)
    with pytest.raises(LearnError, match="outside the input"):
        write_learned(r, model / "sub")


def test_unexercised_parameter_keeps_its_prior(setup, tmp_path):
    _root, model, true, compiled = setup
    # with at most one step per episode and only some actions tried, grab may never run
    logs = run_episodes(compiled, str(true), range(5000, 5003), tmp_path / "few", max_steps=1)
    r = learn(model, logs, prior_strength=4)
    for p in r.params:
        if not p["exercised"]:
            assert p["new"] == pytest.approx(p["old"])
            assert "keeps its prior" in p["note"]
    assert any(not p["exercised"] for p in r.params)
    assert np.isfinite(r.log_likelihood)


def test_state_limit_keeps_the_most_probable_states_and_says_so(setup, big_logs):
    _root, model, _true, _c = setup
    exact = learn(model, big_logs[:30], prior_strength=2)
    assert exact.approximations == []
    beam = learn(model, big_logs[:30], prior_strength=2, max_states=1)
    assert beam.approximations and "most probable" in beam.approximations[0]
    # an episode whose later steps need a state the cut dropped is skipped, with its line
    assert len(beam.episodes) + len(beam.problems) == len(exact.episodes)
    assert all("cannot happen" in p.what for p in beam.problems)
    a = {p["parameter"]: p["new"] for p in exact.params}
    b = {p["parameter"]: p["new"] for p in beam.params}
    assert all(abs(a[k] - b[k]) < 0.15 for k in a)


def test_an_observed_skill_is_estimated_by_its_logged_frequency(setup, big_logs):
    """Success is observable for move and grab, so EM's estimate must be exactly the logged
    frequency shrunk by the prior, ``(successes + s·θ) / (attempts + s)``, with invalid
    attempts (preconditions false in the true state) counted as no draw at all."""
    import json

    _root, model, _true, _c = setup
    counts = {"move": [0, 0, 0], "grab": [0, 0, 0]}  # success, failure, invalid
    for path in big_logs:
        for line in path.read_text().splitlines():
            rec = json.loads(line)
            if rec.get("type") != "step":
                continue
            name = rec["action"].split("(")[0]
            if name in counts:
                obs = rec["observation"]
                counts[name][("success", "failure", "invalid").index(obs)] += 1
    r = learn(model, big_logs, prior_strength=2)
    rows = {p["parameter"]: p for p in r.params}
    for name, old in (("move", 0.8), ("grab", 0.7)):
        ok, bad, invalid = counts[name]
        assert ok > 50 and bad > 20 and invalid > 20, counts
        row = rows[f"{name}.success_probability"]
        assert row["events"] == pytest.approx(ok + bad)
        assert row["new"] == pytest.approx((ok + 2 * old) / (ok + bad + 2), abs=1e-4)
