"""End to end through real ROS: DispatcherExecutor -> TCP -> dispatcher (/usr/bin/python3) ->
rospy services -> the simulated ARMadillo robot node, whose true world must reach the goal."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rospomdp.execution.dispatcher import DispatcherExecutor, model_observations
from rospomdp.execution.executor import ActionCall
from rospomdp.ros.launch import start_dispatcher, start_robot

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
ARMADILLO = ROOT / "examples" / "armadillo"
R = "armadillo"


@pytest.fixture(scope="module")
def model():
    from rospomdp.io.plp import read_plp_folder

    return read_plp_folder(ARMADILLO)


def _stack(ros_master, tmp_path, world, seed, mapping=None, extra_args=None):
    trace = tmp_path / f"trace_w{world}.jsonl"
    extra = ["--trace", str(trace)]
    if mapping is not None:
        extra += ["--mapping", str(mapping)]
    robot = start_robot(ros_master, ARMADILLO, world=world, seed=seed, logdir=tmp_path,
                        extra_args=extra)  # fmt: skip
    disp = start_dispatcher(ros_master, mapping or ARMADILLO / "ros" / "mapping.yaml",
                            logdir=tmp_path, extra_args=extra_args)  # fmt: skip
    return robot, disp, trace


class Script:
    """The paper's action sequence, repeating each Achieve action until it reports success."""

    def __init__(self, ex: DispatcherExecutor):
        self.ex = ex
        self.outcomes: list[tuple[ActionCall, object]] = []

    def do(self, schema: str, *args: str, until_success: bool = True) -> str:
        for _ in range(6):
            o = self.ex.execute(ActionCall(schema, (R, *args)), timeout=10)
            self.outcomes.append((ActionCall(schema, (R, *args)), o))
            assert o.status == "ok", o
            if not until_success or o.observation == "success":
                return o.observation
        raise AssertionError(f"{schema}{args} never succeeded")

    def go(self, here: str, there: str) -> str:
        self.do("robot_navigation", here, there)
        return there


def _check_trace(trace: Path, script: Script) -> list[dict]:
    steps = [json.loads(x) for x in trace.read_text().splitlines()]
    # nothing lost: every executed action is one robot step with the same observation
    assert [s["action"] for s in steps] == [c.name for c, _ in script.outcomes]
    assert [s["observation"] for s in steps] == [o.observation for _, o in script.outcomes]
    assert steps[-1]["done"] is True and not any(s["done"] for s in steps[:-1])
    return steps


def test_world1_paper_sequence(ros_master, tmp_path, model):
    robot, disp, trace = _stack(ros_master, tmp_path, world=1, seed=11)
    try:
        with DispatcherExecutor(disp.info["url"], model_name=model.name,
                                model_hash=model.content_hash,
                                observations=model_observations(model)) as ex:  # fmt: skip
            s = Script(ex)
            at = s.go("near_elevator1", "corridor")
            seen = [s.do("sense_object", "can", at, until_success=False) for _ in range(3)]
            assert set(seen) <= {"observed_true", "observed_false", "failure"}
            s.do("pick_unknown", "can", at)
            at = s.go(at, "auditorium")
            s.do("place_unknown", "can", "table3", at)
            s.go(at, "near_elevator1")
        steps = _check_trace(trace, s)
        assert sum(st["reward"] for st in steps) > 0  # the goal's 1400 outweighs the costs
    finally:
        disp.stop()
        robot.stop()


def test_world2_paper_sequence(ros_master, tmp_path, model):
    robot, disp, trace = _stack(ros_master, tmp_path, world=2, seed=5)
    try:
        with DispatcherExecutor(disp.info["url"], model_name=model.name,
                                observations=model_observations(model)) as ex:  # fmt: skip
            s = Script(ex)
            at = s.go("near_elevator1", "corridor")
            for _ in range(3):
                s.do("sense_object", "can", at, until_success=False)
            # picking where the can is not is invalid on the real robot too
            o = ex.execute(ActionCall("pick_unknown", (R, "can", at)), timeout=10)
            s.outcomes.append((ActionCall("pick_unknown", (R, "can", at)), o))
            assert (o.status, o.observation) == ("ok", "invalid")
            for nxt in ("corner_area", "outside_lab211"):
                at = s.go(at, nxt)
            s.do("pick_unknown", "can", at)
            for nxt in ("corner_area", "auditorium"):
                at = s.go(at, nxt)
            s.do("place_unknown", "can", "table3", at)
            s.go(at, "near_elevator1")
        _check_trace(trace, s)
    finally:
        disp.stop()
        robot.stop()


def test_scaffolded_mapping_runs_unchanged(ros_master, tmp_path, model):
    """``scaffold`` output works as is: the robot serves it, the dispatcher calls it."""
    from rospomdp.ros.scaffold import scaffold

    files = scaffold(model, tmp_path / "gen")
    mapping = tmp_path / "gen" / "mapping.yaml"
    assert mapping in files and (tmp_path / "gen" / "srv" / "place_unknown.srv").is_file()
    robot, disp, trace = _stack(ros_master, tmp_path, world=1, seed=2, mapping=mapping)
    try:
        with DispatcherExecutor(disp.info["url"], model_name=model.name,
                                observations=model_observations(model)) as ex:  # fmt: skip
            o = ex.execute(ActionCall("robot_navigation", (R, "near_elevator1", "corridor")), 10)
            assert o.status == "ok" and o.observation in ("success", "failure")
            o = ex.execute(ActionCall("robot_navigation", (R, "lab211", "elevator1")), 10)
            assert (o.status, o.observation) == ("ok", "invalid")  # pruned: never legal
    finally:
        disp.stop()
        robot.stop()


def test_robot_sense_outcomes_follow_the_model(ros_master, tmp_path, model):
    """Chi-square (fixed seed): sense_object at the can's location, through the whole chain,
    reports failure / observed_false / observed_true with p = 0.01, 0.99*0.2, 0.99*0.8."""
    from scipy.stats import chisquare

    # 150 calls back to back: lift the per-connection rate limit (10/s) for this statistic
    robot, disp, _ = _stack(ros_master, tmp_path, world=1, seed=123, extra_args=["--rate", "1e4"])
    try:
        with DispatcherExecutor(disp.info["url"], model_name=model.name,
                                observations=model_observations(model)) as ex:  # fmt: skip
            assert (
                ex.execute(
                    ActionCall("robot_navigation", (R, "near_elevator1", "corridor"))
                ).observation
                == "success"
            )  # seed 123: the first navigation succeeds
            n = 150
            counts = {"failure": 0, "observed_false": 0, "observed_true": 0}
            for _ in range(n):
                o = ex.execute(ActionCall("sense_object", (R, "can", "corridor")))
                counts[o.observation] += 1
        p = [0.01, 0.99 * 0.2, 0.99 * 0.8]
        obs = [counts["failure"], counts["observed_false"], counts["observed_true"]]
        # pool the rare 'failure' cell with 'observed_false' so every expected count is >= 5
        stat = chisquare([obs[0] + obs[1], obs[2]], [n * (p[0] + p[1]), n * p[2]])
        assert stat.pvalue > 0.001, (obs, stat)
    finally:
        disp.stop()
        robot.stop()


def test_launch_armadillo_starts_and_stops_everything(model):
    from rospomdp.ros.launch import launch_armadillo

    with launch_armadillo(ARMADILLO, world=2, seed=1) as stack:
        assert stack.launch.alive()
        with DispatcherExecutor(stack.url, model_name=model.name,
                                observations=model_observations(model)) as ex:  # fmt: skip
            o = ex.execute(ActionCall("pick_unknown", (R, "can", "corridor")))
            assert (o.status, o.observation) == ("ok", "invalid")  # not near it, not there
    assert not stack.launch.alive()  # every node it started: tests/ros/test_launch.py
