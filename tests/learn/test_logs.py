"""Logs that are truncated, hand-edited or from another model are reported with file and line
and skipped; with none left, learning refuses."""

from __future__ import annotations

import json

import pytest

from rospomdp.execution.session import compile_path
from rospomdp.learn.api import learn
from rospomdp.learn.outcomes import LearnError

from .episodes import run_episodes
from .small_model import TRUTH, write_model


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    root = tmp_path_factory.mktemp("logs")
    model = write_model(root / "model")
    true = write_model(root / "true", **TRUTH)
    return model, run_episodes(compile_path(model), str(true), range(6), root / "logs")


def _lines(p):
    return p.read_text().split("\n")


def _problems(model, paths, **kw):
    r = learn(model, paths, **kw)
    return {p.file: p for p in r.problems}, r


def test_truncated_torn_and_edited_logs_are_skipped_with_their_line(logs, tmp_path):
    model, paths = logs
    good = paths[0]
    lines = _lines(good)
    cut = tmp_path / "cut.jsonl"  # no end record
    cut.write_text("\n".join(lines[:3]) + "\n")
    torn = tmp_path / "torn.jsonl"  # cut mid-line
    torn.write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])
    bad_json = tmp_path / "bad.jsonl"
    bad_json.write_text("\n".join(lines[:2] + ["{oops"] + lines[2:]))
    renum = tmp_path / "renum.jsonl"  # a step removed by hand: t jumps
    renum.write_text("\n".join(lines[:2] + lines[3:]))
    edited = tmp_path / "edited.jsonl"  # an observation the action cannot report
    recs = [json.loads(x) for x in lines if x]
    step = next(i for i, r in enumerate(recs) if r["type"] == "step")
    recs[step]["observation"] = "observed_true" if "move" in recs[step]["action"] else "banana"
    edited.write_text("\n".join(json.dumps(r) for r in recs) + "\n")
    probs, r = _problems(model, [good, cut, torn, bad_json, renum, edited])
    assert r.episodes == [str(good)]
    assert probs[str(cut)].line == 3 and "truncated" in probs[str(cut)].what
    assert probs[str(torn)].line == 4 and "torn" in probs[str(torn)].what
    assert probs[str(bad_json)].line == 3 and "not JSON" in probs[str(bad_json)].what
    assert probs[str(renum)].line == 3 and "t=" in probs[str(renum)].what
    assert probs[str(edited)].line == step + 1 and "observation" in probs[str(edited)].what
    assert {s["file"] for s in r.as_dict()["skipped"]} == set(probs)


def test_impossible_steps_are_found_by_the_smoother(logs, tmp_path):
    """A hand edit that keeps every symbol legal but contradicts the dynamics."""
    model, paths = logs
    recs = [json.loads(x) for x in _lines(paths[1]) if x]
    steps = [i for i, r in enumerate(recs) if r["type"] == "step"]
    i = steps[0]
    recs[i]["action"], recs[i]["observation"], recs[i]["reward"] = "move(r,b,a)", "success", -2.0
    # the robot starts at a: moving from b is invalid, so 'success' cannot happen
    edited = tmp_path / "dyn.jsonl"
    edited.write_text("\n".join(json.dumps(r) for r in recs) + "\n")
    probs, _r = _problems(model, [paths[0], edited])
    assert probs[str(edited)].line == i + 1
    assert "cannot happen" in probs[str(edited)].what


def test_logs_of_another_model_are_refused_unless_accepted(logs, tmp_path):
    model, paths = logs
    other = write_model(tmp_path / "other", move=0.5)
    with pytest.raises(LearnError, match="no usable episode log.*--logs-model"):
        learn(other, paths)
    r = learn(other, paths, accepted_hashes={compile_path(model).model_hash})
    assert len(r.episodes) == len(paths)


def test_duplicate_episode_is_skipped(logs, tmp_path):
    model, paths = logs
    copy = tmp_path / "copy.jsonl"
    copy.write_text(paths[0].read_text())
    probs, r = _problems(model, [paths[0], copy])
    assert "already read" in probs[str(copy)].what and len(r.episodes) == 1
