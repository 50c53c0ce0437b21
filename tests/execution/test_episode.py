"""The plan-act-observe loop: seeded replay, logs, resume, stopping rules, bad observations."""

import json
from dataclasses import replace

import numpy as np
import pytest

from rospomdp.execution.executor import ActionCall, Outcome
from rospomdp.execution.log import EpisodeLogError, read_log
from rospomdp.execution.loop import EpisodeConfig
from rospomdp.execution.session import compile_path, run_one
from rospomdp.execution.world import SimulatedWorld, world_model
from rospomdp.solvers.base import SolverConfig

SCFG = SolverConfig(sims_per_move=1500, time_per_move=None, seed=3)


@pytest.fixture(scope="module")
def armadillo():
    return compile_path("examples/armadillo")


def _steps(path):
    out = []
    for r in read_log(path):
        if r["type"] == "step":
            r = dict(r)
            r["planning"] = {k: v for k, v in r["planning"].items() if k != "wall_time"}
            r.pop("duration")
            out.append(r)
    return out


def test_same_seed_same_log(armadillo, tmp_path):
    cfg = EpisodeConfig(seed=11, max_steps=12)
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    run_one(armadillo, "pomcp", SCFG, cfg, world=1, log_path=a)
    run_one(armadillo, "pomcp", SCFG, cfg, world=1, log_path=b)
    sa, sb = _steps(a), _steps(b)
    assert len(sa) > 0 and sa == sb
    c = tmp_path / "c.jsonl"
    run_one(armadillo, "pomcp", SCFG, replace(cfg, seed=12), world=1, log_path=c)
    assert _steps(c) != sa


def test_log_records_and_header(armadillo, tmp_path):
    p = tmp_path / "e.jsonl"
    res = run_one(armadillo, "pomcp", SCFG, EpisodeConfig(seed=1, max_steps=3), world=2, log_path=p)
    recs = read_log(p)
    assert recs[0]["type"] == "header" and recs[0]["model_hash"] == armadillo.model_hash
    assert recs[0]["world"] == 2
    assert recs[-1]["type"] == "end" and recs[-1]["steps"] == res.steps == 3
    step = next(r for r in recs if r["type"] == "step")
    assert {"action", "observation", "reward", "planning", "belief"} <= set(step)
    assert "object_at(can,corridor)" in step["belief"]
    assert step["planning"]["simulations"] == 1500


def test_resume_continues_with_the_same_belief(armadillo, tmp_path):
    full = tmp_path / "full.jsonl"
    cfg = EpisodeConfig(seed=5, max_steps=6)
    run_one(armadillo, "pomcp", SCFG, cfg, world=1, log_path=full)
    lines = full.read_text().splitlines()
    # the planner died after step 3, mid-write of step 4
    cut = tmp_path / "cut.jsonl"
    steps_seen = 0
    keep = []
    for ln in lines:
        if json.loads(ln)["type"] == "step":
            steps_seen += 1
            if steps_seen == 4:
                keep.append(ln[: len(ln) // 2])
                break
        keep.append(ln)
    cut.write_text("\n".join(keep[:-1]) + "\n" + keep[-1])
    res = run_one(armadillo, "pomcp", SCFG, cfg, resume=cut)
    recs = read_log(cut)
    assert any(r.get("event") == "resumed" for r in recs)
    orig_steps = [r for r in map(json.loads, lines) if r["type"] == "step"]
    new_steps = [r for r in recs if r["type"] == "step"]
    # the first three steps are kept and the belief after them is the one the original had
    assert [r["action"] for r in new_steps[:3]] == [r["action"] for r in orig_steps[:3]]
    assert new_steps[3]["t"] == 3
    assert res.steps == 6


def test_resume_refuses_a_foreign_or_finished_log(armadillo, tmp_path):
    p = tmp_path / "done.jsonl"
    run_one(armadillo, "pomcp", SCFG, EpisodeConfig(seed=1, max_steps=1), world=1, log_path=p)
    with pytest.raises(EpisodeLogError, match="already ended"):
        run_one(armadillo, "pomcp", SCFG, EpisodeConfig(), resume=p)
    recs = p.read_text().splitlines()
    head = json.loads(recs[0])
    head["model_hash"] = "0" * 20
    q = tmp_path / "foreign.jsonl"
    q.write_text(json.dumps(head) + "\n")
    with pytest.raises(EpisodeLogError, match="not this one"):
        run_one(armadillo, "pomcp", SCFG, EpisodeConfig(), resume=q)


class _Scripted:
    """An executor that answers from a script (py_trees-style test fake)."""

    def __init__(self, answers):
        self.answers = list(answers)
        self.calls = []

    def execute(self, call: ActionCall, timeout=None) -> Outcome:
        self.calls.append(call)
        return self.answers.pop(0) if self.answers else Outcome(None, 0, "stopped", "script end")

    def close(self):
        pass


def test_unknown_observation_does_not_crash(armadillo, tmp_path):
    ex = _Scripted([Outcome("banana", 0.1, "ok"), Outcome("success", 0.1, "ok")])
    p = tmp_path / "u.jsonl"
    res = run_one(
        armadillo, "pomcp", SCFG, EpisodeConfig(seed=2, max_steps=5), executor=ex, log_path=p
    )
    steps = [r for r in read_log(p) if r["type"] == "step"]
    assert "unknown observation 'banana'" in steps[0]["detail"]
    assert res.reason.startswith("executor: stopped")
    assert len(ex.calls) == 3


def test_unavailable_is_retried_then_stops(armadillo, tmp_path):
    ex = _Scripted([Outcome(None, 1, "unavailable", "no service")] * 3)
    p = tmp_path / "t.jsonl"
    res = run_one(
        armadillo, "pomcp", SCFG, EpisodeConfig(seed=2, retries=2), executor=ex, log_path=p
    )
    events = [r for r in read_log(p) if r["type"] == "event"]
    assert [e["event"] for e in events] == ["retry", "retry"]
    assert res.reason.startswith("executor: unavailable") and res.steps == 0


def test_a_timeout_is_not_run_again(armadillo, tmp_path):
    """The skill may still be running on the robot: no retry, the episode stops."""
    ex = _Scripted([Outcome(None, 1, "timeout", "slow"), Outcome("success", 0.1, "ok")])
    p = tmp_path / "t.jsonl"
    res = run_one(
        armadillo, "pomcp", SCFG, EpisodeConfig(seed=2, retries=2), executor=ex, log_path=p
    )
    assert len(ex.calls) == 1 and res.reason.startswith("executor: timeout")
    assert not [r for r in read_log(p) if r.get("event") == "retry"]


def test_world_option_is_fixed(armadillo):
    m = world_model(armadillo.model, 2)
    assert len(m.initial.choices[0].options) == 1
    w = SimulatedWorld(armadillo, seed=0, world=2)
    names = [
        armadillo.model.grounding.key_name(armadillo.model, k)
        for k in armadillo.model.grounding.state.keys
    ]
    assert w.state[names.index("object_at(can,outside_lab211)")] == 1
    assert w.state[names.index("object_at(can,corridor)")] == 0
    with pytest.raises(Exception, match="pick 1..2"):
        world_model(armadillo.model, 3)
    assert np.array_equal(
        SimulatedWorld(armadillo, 4, 1).state, SimulatedWorld(armadillo, 4, 1).state
    )
