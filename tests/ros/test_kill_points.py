"""At most once, never lost: the dispatcher is killed at every point of an action's life while
the planner's own loop runs on the real ARMadillo stack (rosmaster, the simulated robot node,
the dispatcher under /usr/bin/python3), restarted on the same port, and the episode log is
checked against the robot node's own trace: every action the robot ran is in the log once,
with the robot's real outcome, and none ran twice."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from rospomdp.ros.launch import free_port, start_dispatcher, start_robot

from .test_planner_faults import _ok_steps_match, _records, _trace, fast_mapping
from .test_planner_ros import ARMADILLO, _executor, _run

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def compiled():
    from rospomdp.execution.session import compile_path

    return compile_path(ARMADILLO)


def _journal(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []


def _wait_for(pred, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        time.sleep(0.02)


def _killed_episode(ros_master, tmp_path, compiled, point: str, steps: int = 2):
    """One episode whose first action meets ``point``; returns (result, log, trace, journal)."""
    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=7, logdir=tmp_path,
                        extra_args=["--trace", str(trace), "--delay", "0.8"])  # fmt: skip
    mapping = fast_mapping(tmp_path, timeout=5.0)
    if point == "both":  # no action may be run again when its outcome is lost
        import yaml

        doc = yaml.safe_load(mapping.read_text())
        for a in doc["actions"].values():
            a["on_interrupt"] = "report"
        mapping.write_text(yaml.safe_dump(doc, sort_keys=False))
    port = free_port()
    journal = tmp_path / "journal.jsonl"
    crash = {} if point in ("during", "both") else {"ROSPOMDP_CRASH_AT": point}
    procs = [start_dispatcher(ros_master, mapping, logdir=tmp_path, port=port, journal=journal,
                              extra_env=crash)]  # fmt: skip

    def supervise():
        first = procs[0]
        if point in ("during", "both"):
            _wait_for(lambda: any(r["event"] == "call" for r in _journal(journal)))
            time.sleep(0.3)  # the robot's skill is running (it takes 0.8 s)
            if point == "both":  # the call keeper dies too: the outcome is really lost
                pids = [r["pid"] for r in _journal(Path(f"{journal}.outcomes"))
                        if r["event"] == "keeper"]  # fmt: skip
                os.kill(pids[-1], signal.SIGKILL)
            first.kill()
        first.proc.wait(30)
        procs.append(start_dispatcher(ros_master, mapping, logdir=tmp_path, port=port,
                                      journal=journal))  # fmt: skip

    sup = threading.Thread(target=supervise, daemon=True)
    sup.start()
    log = tmp_path / "episode.jsonl"
    try:
        with _executor(compiled, procs[0].info["url"], backoff=0.1, max_backoff=0.5) as ex:
            r = _run(compiled, ex, log, seed=7, sims=300, max_steps=steps)
        sup.join(30)
    finally:
        for p in procs:
            p.stop()
        robot.stop()
    # the first dispatcher really died where asked (exit code 86 of the crash point, or SIGKILL)
    assert procs[0].proc.returncode == (86 if crash else -signal.SIGKILL), procs[0].output()
    return r, _records(log), _trace(trace), _journal(journal)


@pytest.mark.parametrize(
    "point",
    ["before_call", "during", pytest.param("after_answer", marks=pytest.mark.slow), "before_reply"],
)
def test_dispatcher_killed_at_every_point_of_an_action(ros_master, tmp_path, compiled, point):
    r, records, robot_steps, journal = _killed_episode(ros_master, tmp_path, compiled, point)
    assert r.steps == 2, r.reason
    steps = _ok_steps_match(records, robot_steps)  # in the log once each, the robot's outcome
    assert len(robot_steps) == 2  # the robot never ran an action twice
    first = steps[0]
    done = [x for x in journal if x["event"] == "done"]
    how = {
        "before_call": lambda resp: not resp.get("recovered"),  # never reached the robot: run
        "during": lambda resp: resp.get("recovered") is True,  # the keeper's record
        "after_answer": lambda resp: resp.get("recovered") is True,
        "before_reply": lambda resp: not resp.get("recovered"),  # journaled: replayed
    }[point]
    assert how(done[0]["response"]), done[0]
    assert done[0]["response"]["observation"] == first["observation"]
    sent = [x for x in records if x.get("event") == "sent"]
    assert sent[0]["t"] == 0 and sent[0]["action"] == first["action"]
    assert records[-1]["type"] == "end"


def test_dispatcher_and_keeper_killed_mid_call_stop_cleanly(ros_master, tmp_path, compiled):
    """Only when the keeper dies as well is the outcome unknown: the robot ran the action once,
    nothing runs it again, and the planner stops saying what to check."""
    r, records, robot_steps, _ = _killed_episode(ros_master, tmp_path, compiled, "both")
    assert r.steps == 0 and "interrupted" in r.reason and "Check the robot" in r.reason
    _wait_for(lambda: len(_trace(tmp_path / "trace.jsonl")) >= 1, 10)
    robot_steps = _trace(tmp_path / "trace.jsonl")
    assert len(robot_steps) == 1  # it did run, once
    bad = [x for x in records if x["type"] == "step"]
    assert len(bad) == 1 and bad[0]["status"] == "error"
    assert bad[0]["action"] == robot_steps[0]["action"]
    assert records[-1]["type"] == "end" and records[-1]["reason"] == r.reason
