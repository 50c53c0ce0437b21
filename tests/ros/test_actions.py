"""Action-server skills through real ROS: an actionlib server in this process, the dispatcher
(and its call keeper) as /usr/bin/python3 children, real TCP from DispatcherExecutor."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from rospomdp.execution.dispatcher import DispatcherExecutor
from rospomdp.execution.executor import ActionCall
from rospomdp.ros.launch import start_dispatcher
from rospomdp.ros.mapping import MappingError, load_mapping

from .conftest import DATA

pytest.importorskip("actionlib")

pytestmark = pytest.mark.ros

ACTIONS = DATA / "actions.yaml"
ARMADILLO = Path(__file__).resolve().parents[2] / "examples" / "armadillo"
SYMBOLS = {
    n: ("failure", "success")
    for n in ("move", "move_long", "move_long_as_failure", "move_slow", "absent")
}


class MoveServer:
    """``/t/move``: works ``goal.seconds``, sending feedback every 50 ms, and succeeds for apple,
    fails for pear; a cancel preempts it at once. Counts goals and preemptions."""

    def __init__(self, rospy, tmp: Path):
        import actionlib

        from rospomdp.ros.srvgen import action_parts, generate_action_modules

        generate_action_modules({"rospomdp_acttest/Move": str(DATA / "Move.action")}, tmp)
        action, _, result, feedback = action_parts("rospomdp_acttest/Move")
        self.goals: list[tuple[str, float]] = []
        self.preempted = 0
        self.lock = threading.Lock()

        def execute(goal):
            with self.lock:
                self.goals.append((goal.target, goal.seconds))
            t0 = time.monotonic()
            while time.monotonic() - t0 < goal.seconds:
                if self.server.is_preempt_requested():
                    with self.lock:
                        self.preempted += 1
                    self.server.set_preempted()
                    return
                self.server.publish_feedback(feedback((time.monotonic() - t0) / goal.seconds))
                time.sleep(0.05)
            self.server.set_succeeded(result("success" if goal.target == "apple" else "failure"))

        self.server = actionlib.SimpleActionServer("/t/move", action, execute, auto_start=False)
        self.server.start()

    def reset(self) -> None:
        with self.lock:
            self.goals.clear()
            self.preempted = 0


@pytest.fixture(scope="module")
def move(ros_node, tmp_path_factory):
    return MoveServer(ros_node, tmp_path_factory.mktemp("action"))


@pytest.fixture(scope="module")
def act_dispatcher(ros_master, move, tmp_path_factory):
    logdir = tmp_path_factory.mktemp("actdisp")
    child = start_dispatcher(ros_master, ACTIONS, logdir=logdir, journal=logdir / "j.jsonl")
    child.journal = logdir / "j.jsonl"  # type: ignore[attr-defined]
    yield child
    child.stop()


def executor(url: str, **kw) -> DispatcherExecutor:
    kw.setdefault("model_name", "actions")
    kw.setdefault("observations", SYMBOLS)
    kw.setdefault("retries", 2)
    kw.setdefault("backoff", 0.05)
    kw.setdefault("slack", 5.0)
    return DispatcherExecutor(url, **kw)


def journaled(journal: Path, rid: str) -> dict:
    for line in journal.read_text().splitlines():
        rec = json.loads(line)
        if rec.get("event") == "done" and rec["id"] == rid:
            return rec["response"]
    raise AssertionError(f"no result for {rid} in {journal}")


def wait_for(pred, limit: float = 5.0) -> bool:
    end = time.monotonic() + limit
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return pred()


def test_goal_succeeds_with_feedback(act_dispatcher, move):
    move.reset()
    with executor(act_dispatcher.info["url"]) as ex:
        o = ex.execute(ActionCall("move", ("apple",)), timeout=5)
        assert (o.status, o.observation) == ("ok", "success"), o
        p = ex.execute(ActionCall("move", ("pear",)), timeout=5)
        assert (p.status, p.observation) == ("ok", "failure"), p
    assert move.goals == [("apple", 0.5), ("pear", 0.5)]
    res = journaled(act_dispatcher.journal, o.extra["request_id"])
    assert res["feedback"] >= 3  # 0.5 s of work, feedback every 50 ms
    assert 0.0 <= float(res["progress"]) <= 1.0
    assert res["raw"] == "success"
    log = act_dispatcher.log_path.read_text()
    assert "move /t/move: feedback 1:" in log


def test_overrunning_goal_is_preempted_and_reported_as_timeout_once(act_dispatcher, move):
    move.reset()
    with executor(act_dispatcher.info["url"]) as ex:
        t0 = time.monotonic()
        o = ex.execute(ActionCall("move_long", ("apple",)), timeout=1)
        took = time.monotonic() - t0
        assert o.status == "timeout", o
        assert "goal cancelled (preempted)" in o.detail, o
        # a dispatcher-side timeout is final: the executor does not send the goal again
        assert wait_for(lambda: move.preempted == 1)
        assert move.goals == [("apple", 30.0)], move.goals
        assert took < 10, took
        # the mapping may turn a timeout into the model's failure
        f = ex.execute(ActionCall("move_long_as_failure", ("pear",)), timeout=1)
        assert (f.status, f.observation) == ("ok", "failure"), f
        assert "timeout" in f.detail
    assert wait_for(lambda: move.preempted == 2)
    assert len(move.goals) == 2
    res = journaled(act_dispatcher.journal, o.extra["request_id"])
    assert res["status"] == "timeout" and res["feedback"] >= 1


def test_planner_cancel_preempts_the_goal(act_dispatcher, move):
    move.reset()
    # the executor's own deadline (20 s + 2 s wait - 19 s) passes long before the dispatcher's
    with executor(act_dispatcher.info["url"], slack=-19.0, retries=0) as ex:
        o = ex.execute(ActionCall("move_slow", ("apple",)), timeout=20)
    assert o.status == "error" and o.extra.get("unknown_fate"), o
    assert wait_for(lambda: move.preempted == 1), "the cancel did not reach the action server"
    assert move.goals == [("apple", 30.0)]


def test_missing_action_server_is_unavailable(act_dispatcher):
    with executor(act_dispatcher.info["url"], retries=0) as ex:
        o = ex.execute(ActionCall("absent", ("apple",)), timeout=3)
    assert o.status == "unavailable", o
    assert "action server /t/nobody_serves_this is not available" in o.detail


def test_mapping_checks_action_entries(tmp_path):
    m = load_mapping(ACTIONS)
    assert m.actions["move"].kind == "action" and m.actions["move"].feedback_field == "progress"
    assert set(m.action_files) == {"rospomdp_acttest/Move"}
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "version: 1\nactions:\n  a:\n    service: /x\n    action_server: /y\n"
        "    type: p/T\n    response: {field: r}\n"
    )
    with pytest.raises(MappingError, match="either 'service' or 'action_server'"):
        load_mapping(bad)
    bad.write_text(
        "version: 1\nactions:\n  a:\n    service: /x\n    type: p/T\n    feedback: f\n"
        "    response: {field: r}\n"
    )
    with pytest.raises(MappingError, match="feedback field of an action_server entry"):
        load_mapping(bad)


def test_generated_action_types_match_catkins(tmp_path):
    """The run-time expansion of actionlib's own Test.action gives the md5 sums of the types
    catkin generated for it (the Debian package's actionlib.msg)."""
    import importlib

    import actionlib.msg

    from rospomdp.ros.srvgen import generate_action_modules

    (tmp_path / "Test.action").write_text("int32 goal\n---\nint32 result\n---\nint32 feedback\n")
    generate_action_modules({"rospomdp_md5test/Test": str(tmp_path / "Test.action")}, tmp_path)
    gen = importlib.import_module("rospomdp_md5test.msg")
    for k in ("Goal", "Result", "Feedback", "Action", "ActionGoal", "ActionResult",
              "ActionFeedback"):  # fmt: skip
        assert getattr(gen, f"Test{k}")._md5sum == getattr(actionlib.msg, f"Test{k}")._md5sum, k


def test_armadillo_episode_with_navigation_as_an_action(ros_master, tmp_path):
    """POMCP plans the paper's task; navigation goes TCP -> dispatcher -> actionlib goal ->
    the robot's action server (PLP runtime 20 s x 0.02, with feedback); the true world reaches
    the goal and every navigation result carries its feedback count."""
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.ros.launch import start_robot
    from rospomdp.solvers.base import PomcpConfig, SolverConfig

    mapping = ARMADILLO / "ros" / "mapping_action.yaml"
    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=1, logdir=tmp_path,
                        extra_args=["--trace", str(trace), "--mapping", str(mapping),
                                    "--time-scale", "0.02"])  # fmt: skip
    journal = tmp_path / "j.jsonl"
    disp = start_dispatcher(ros_master, mapping, logdir=tmp_path, journal=journal)
    compiled = compile_path(ARMADILLO)
    try:
        with DispatcherExecutor.for_model(disp.info["url"], compiled.model) as ex:
            scfg = SolverConfig(sims_per_move=5000, time_per_move=None, seed=1,
                                pomcp=PomcpConfig(candidates="state"))  # fmt: skip
            r = run_one(compiled, "pomcp", scfg, EpisodeConfig(seed=1, max_steps=25),
                        executor=ex, log_path=tmp_path / "episode.jsonl")  # fmt: skip
        assert r.reached_goal, r.reason
        steps = [json.loads(x) for x in trace.read_text().splitlines()]
        assert steps[-1]["done"] is True and not any(s["done"] for s in steps[:-1])
        logged = [
            s for s in map(json.loads, (tmp_path / "episode.jsonl").read_text().splitlines())
            if s["type"] == "step"
        ]  # fmt: skip
        assert [(s["action"], s["observation"]) for s in logged] == [
            (s["action"], s["observation"]) for s in steps
        ]  # each goal ran once: nothing lost or doubled
        done = [json.loads(x)["response"] for x in journal.read_text().splitlines()
                if json.loads(x).get("event") == "done"]  # fmt: skip
        navs = [d for d, s in zip(done, logged, strict=True)
                if s["action"].startswith("robot_navigation") and s["observation"] != "invalid"]  # fmt: skip
        assert navs and all(d["feedback"] >= 2 for d in navs), navs
        assert all(d.get("progress") == "1.0" for d in navs)
    finally:
        disp.stop()
        robot.stop()


def test_robot_navigation_goal_preempted_at_its_deadline_leaves_the_world(ros_master, tmp_path):
    """The robot's navigation takes its 20 s PLP runtime (time scale 1); a 1 s deadline cancels
    it: reported as timeout, preempted by the robot, the true state unchanged (no trace step),
    and the next navigation (time scale irrelevant for an invalid one) still answers."""
    from rospomdp.execution.dispatcher import model_observations
    from rospomdp.io.plp import read_plp_folder
    from rospomdp.ros.launch import start_robot

    model = read_plp_folder(ARMADILLO)
    mapping = ARMADILLO / "ros" / "mapping_action.yaml"
    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=2, logdir=tmp_path,
                        extra_args=["--trace", str(trace), "--mapping", str(mapping)])  # fmt: skip
    disp = start_dispatcher(ros_master, mapping, logdir=tmp_path)
    try:
        with DispatcherExecutor(disp.info["url"], model_name=model.name,
                                observations=model_observations(model)) as ex:  # fmt: skip
            nav = ActionCall("robot_navigation", ("armadillo", "near_elevator1", "corridor"))
            o = ex.execute(nav, timeout=1)
            assert o.status == "timeout" and "goal cancelled (preempted)" in o.detail, o
            bad = ActionCall("robot_navigation", ("armadillo", "lab211", "elevator1"))
            o = ex.execute(bad, timeout=5)  # pruned, never legal: invalid at once
            assert (o.status, o.observation) == ("ok", "invalid"), o
        assert wait_for(lambda: "preempted after" in robot.log_path.read_text())
        steps = [json.loads(x) for x in trace.read_text().splitlines()]
        assert [s["action"] for s in steps] == ["robot_navigation(armadillo,lab211,elevator1)"]
    finally:
        disp.stop()
        robot.stop()


def test_scaffolded_action_mapping_runs_unchanged(ros_master, tmp_path):
    """``scaffold(..., actions=[robot_navigation])`` output works as is: the robot serves the
    navigation action server, the dispatcher sends it goals."""
    from rospomdp.errors import ModelError
    from rospomdp.execution.dispatcher import model_observations
    from rospomdp.io.plp import read_plp_folder
    from rospomdp.ros.launch import start_robot
    from rospomdp.ros.scaffold import scaffold

    model = read_plp_folder(ARMADILLO)
    with pytest.raises(ModelError, match="did you mean 'robot_navigation'"):
        scaffold(model, tmp_path / "bad", actions=["robot_navigaton"])
    files = scaffold(model, tmp_path / "gen", actions=["robot_navigation"])
    mapping = tmp_path / "gen" / "mapping.yaml"
    assert tmp_path / "gen" / "action" / "robot_navigation.action" in files
    assert not (tmp_path / "gen" / "srv" / "robot_navigation.srv").exists()
    m = load_mapping(mapping)
    assert m.actions["robot_navigation"].kind == "action"
    assert m.actions["sense_object"].kind == "service"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=2, logdir=tmp_path,
                        extra_args=["--mapping", str(mapping), "--time-scale", "0.01"])  # fmt: skip
    disp = start_dispatcher(ros_master, mapping, logdir=tmp_path)
    try:
        with DispatcherExecutor(disp.info["url"], model_name=model.name,
                                observations=model_observations(model)) as ex:  # fmt: skip
            o = ex.execute(ActionCall("robot_navigation", ("armadillo", "near_elevator1",
                                                           "corridor")), 10)  # fmt: skip
            assert o.status == "ok" and o.observation in ("success", "failure"), o
            o = ex.execute(ActionCall("sense_object", ("armadillo", "can", "corridor")), 10)
            assert o.status == "ok", o
        assert "/robot_navigation: feedback 1:" in disp.log_path.read_text()
    finally:
        disp.stop()
        robot.stop()
