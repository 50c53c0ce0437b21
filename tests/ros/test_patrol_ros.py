"""The patrol example (Maintain + Detect PLPs) through real ROS: the simulated rover
(examples/patrol/ros/robot_node.py) serves navigation and guarding as actionlib servers,
localization as a service and the intruder detector as one topic per room; the planner
drives it over TCP through the dispatcher and reaches the goal."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rospomdp.execution.dispatcher import DispatcherExecutor
from rospomdp.ros.launch import start_dispatcher, start_robot

pytest.importorskip("actionlib")

pytestmark = pytest.mark.ros

PATROL = Path(__file__).resolve().parents[2] / "examples" / "patrol"


@pytest.mark.parametrize("world", [1, 2])
def test_patrol_episode_reaches_its_goal_through_ros(ros_master, tmp_path, world):
    """Each logged step is the rover's step (nothing lost or doubled; a Detect call is one
    reading of the detector topic), the Detect steps come back from the topic as detected /
    not_detected, and the true world reaches the goal."""
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.solvers.base import SolverConfig

    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, PATROL, world=world, seed=world, logdir=tmp_path,
                        extra_args=["--trace", str(trace), "--time-scale", "0.01"])  # fmt: skip
    journal = tmp_path / "j.jsonl"
    disp = start_dispatcher(ros_master, PATROL / "ros" / "mapping.yaml", logdir=tmp_path,
                            journal=journal)  # fmt: skip
    compiled = compile_path(PATROL)
    log_path = tmp_path / "episode.jsonl"
    try:
        with DispatcherExecutor.for_model(disp.info["url"], compiled.model) as ex:
            scfg = SolverConfig(sims_per_move=2000, time_per_move=None, seed=world)
            r = run_one(compiled, "pomcp", scfg, EpisodeConfig(seed=world, max_steps=30),
                        executor=ex, log_path=log_path)  # fmt: skip
        assert r.reached_goal, r.reason
        rover = [json.loads(x) for x in trace.read_text().splitlines()]
        assert rover[-1]["done"] is True and not any(s["done"] for s in rover[:-1])
        steps = [s for s in map(json.loads, log_path.read_text().splitlines())
                 if s["type"] == "step"]  # fmt: skip
        assert [s["action"] for s in steps] == [s["action"] for s in rover]
        for s, t in zip(steps, rover, strict=True):  # an invalid Detect reads "nothing seen"
            want = "not_detected" if t["observation"] == "invalid" and "detect" in t["action"] \
                else t["observation"]  # fmt: skip
            assert s["observation"] == want, (s, t)
        detects = [s for s in steps if s["action"].startswith("detect_intruder")]
        assert detects and {s["observation"] for s in detects} <= {"detected", "not_detected"}
        assert steps[-1]["action"].startswith("guard") and steps[-1]["observation"] == "success"
        done = [json.loads(x)["response"] for x in journal.read_text().splitlines()
                if json.loads(x).get("event") == "done"]  # fmt: skip
        assert len(done) == len(steps)
        for d, s in zip(done, steps, strict=True):
            if s["observation"] == "detected":
                assert d["raw"] == "true"
            elif s["observation"] == "not_detected":
                assert "no message on /patrol/rover/detector/" in d["detail"]
    finally:
        disp.stop()
        robot.stop()
