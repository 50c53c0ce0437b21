"""Faults injected into the real ARMadillo setup while the planner's loop runs: the simulated
robot misbehaves on a chosen call (``robot_node.py --fault N:KIND``), stops, or the dispatcher
is killed mid-action. Each test checks the outcome and the episode log against the robot's own
trace: no step the robot took is missing from the log, and the stop reason is logged."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
import yaml

from rospomdp.ros.launch import free_port, start_dispatcher, start_robot

from .test_planner_ros import ARMADILLO, MAPPING, _executor, _run

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def compiled():
    from rospomdp.execution.session import compile_path

    return compile_path(ARMADILLO)


def fast_mapping(tmp_path: Path, timeout: float = 1.5, wait: float = 0.5) -> Path:
    """The example mapping with short timeouts (and absolute .srv paths)."""
    doc = yaml.safe_load(MAPPING.read_text())
    doc["srv"] = {t: str((MAPPING.parent / p).resolve()) for t, p in doc["srv"].items()}
    for a in doc["actions"].values():
        a["timeout"] = timeout
        a["wait"] = wait
    p = tmp_path / "fast_mapping.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def _records(log: Path) -> list[dict]:
    return [json.loads(x) for x in log.read_text().splitlines()]


def _trace(trace: Path) -> list[dict]:
    return [json.loads(x) for x in trace.read_text().splitlines()] if trace.exists() else []


def _episode(ros_master, tmp_path, compiled, *, faults=(), delay=0.0, steps=4, on_step=None,
             mapping=None, journal=None, port=None, retries=5):  # fmt: skip
    trace = tmp_path / "trace.jsonl"
    extra = ["--trace", str(trace), *(a for f in faults for a in ("--fault", f))]
    if delay:
        extra += ["--delay", str(delay)]
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=7, logdir=tmp_path, extra_args=extra)
    mapping = mapping or fast_mapping(tmp_path)
    procs = [start_dispatcher(ros_master, mapping, logdir=tmp_path, port=port, journal=journal)]
    log = tmp_path / "episode.jsonl"
    try:
        with _executor(compiled, procs[0].info["url"], retries=retries, backoff=0.2) as ex:
            hook = (lambda rec: on_step(rec, robot, procs, mapping)) if on_step else None
            r = _run(compiled, ex, log, seed=7, sims=300, max_steps=steps, on_step=hook)
    finally:
        for p in procs:
            p.stop()
        robot.stop()
    return r, _records(log), _trace(trace)


def _ok_steps_match(records, robot_steps):
    steps = [x for x in records if x["type"] == "step" and x["status"] == "ok"]
    assert [(s["action"], s["observation"]) for s in steps] == [
        (t["action"], t["observation"]) for t in robot_steps
    ]
    return steps


def test_handler_raises_stops_cleanly_with_the_reason(ros_master, tmp_path, compiled):
    r, records, robot_steps = _episode(ros_master, tmp_path, compiled, faults=["3:raise"])
    assert r.steps == 2 and "executor: error" in r.reason and "injected fault" in r.reason
    _ok_steps_match(records, robot_steps)
    bad = [x for x in records if x["type"] == "step" and x["status"] != "ok"]
    assert len(bad) == 1 and bad[0]["observation"] is None
    assert records[-1]["type"] == "end" and records[-1]["reason"] == r.reason


def test_handler_hangs_stops_without_running_it_again(ros_master, tmp_path, compiled):
    """The skill may still be running when its call times out: the loop does not send it
    again (it used to, under a new id); the episode stops with the reason."""
    r, records, robot_steps = _episode(ros_master, tmp_path, compiled, faults=["2:hang"])
    assert r.steps == 1 and r.reason.startswith("executor: timeout")
    assert "did not answer within 1.5 s" in r.reason
    assert not [x for x in records if x.get("event") == "retry"]
    assert len([x for x in records if x.get("event") == "sent"]) == 2
    _ok_steps_match(records, robot_steps)


def test_garbage_response_stops_cleanly(ros_master, tmp_path, compiled):
    r, records, robot_steps = _episode(ros_master, tmp_path, compiled, faults=["2:garbage"])
    assert r.steps == 1 and "result='banana'" in r.reason and "not in the mapping" in r.reason
    _ok_steps_match(records, robot_steps)


def test_robot_crash_mid_call_stops_cleanly(ros_master, tmp_path, compiled):
    r, records, robot_steps = _episode(ros_master, tmp_path, compiled, faults=["3:crash"])
    assert r.steps == 2 and r.reason.startswith("executor: error: service /armadillo/")
    assert "transport error" in r.reason
    _ok_steps_match(records, robot_steps)


def test_services_gone_is_retried_then_a_clean_stop(ros_master, tmp_path, compiled):
    def on_step(rec, robot, procs, mapping):
        if rec.t == 1:
            robot.stop()  # every service of the robot disappears

    r, records, robot_steps = _episode(ros_master, tmp_path, compiled, on_step=on_step)
    assert r.steps == 2 and r.reason.startswith("executor: unavailable: service /armadillo/")
    assert "is not available" in r.reason
    assert len([x for x in records if x.get("event") == "retry"]) == 2  # EpisodeConfig.retries
    _ok_steps_match(records, robot_steps)


def test_dispatcher_killed_mid_action(ros_master, tmp_path, compiled):
    """SIGKILL while step 2's skill runs (each skill takes 0.8 s), restart 0.3 s later with the
    same journal and port. The call keeper outlives the dispatcher and records the robot's
    answer; the restarted dispatcher answers the planner's resent request with it. Whatever
    the cut action and its on_interrupt policy: the robot ran it once, the log has its real
    outcome, and the episode goes on."""
    port = free_port()
    journal = tmp_path / "journal.jsonl"

    def on_step(rec, robot, procs, mapping):
        if rec.t == 1:

            def kill_and_restart():
                procs[0].kill()
                restart = lambda: procs.append(  # noqa: E731
                    start_dispatcher(
                        ros_master, mapping, logdir=tmp_path, port=port, journal=journal
                    )  # fmt: skip
                )
                threading.Timer(0.3, restart).start()

            threading.Timer(0.4, kill_and_restart).start()

    slow = fast_mapping(tmp_path, timeout=5.0)
    r, records, robot_steps = _episode(ros_master, tmp_path, compiled, delay=0.8, steps=4,
                                       on_step=on_step, mapping=slow, journal=journal, port=port,
                                       retries=10)  # fmt: skip
    assert r.steps == 4, r.reason
    steps = _ok_steps_match(records, robot_steps)  # each robot step once, none missing
    assert len(steps) == 4 and len(robot_steps) == 4
    outcomes = [
        json.loads(x) for x in (tmp_path / "journal.jsonl.outcomes").read_text().splitlines()
    ]
    cut = [x for x in outcomes if x["event"] == "outcome"][2]
    assert cut["result"]["observation"] == steps[2]["observation"]
    assert records[-1]["type"] == "end" and records[-1]["reason"] == r.reason
