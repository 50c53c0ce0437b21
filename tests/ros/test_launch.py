"""The ROS packages (``ros/rospomdp``, ``examples/armadillo/ros``) and their launch files, run
with Debian's real ``roslaunch``: the nodes take their settings from rosparam, an episode
reaches the goal through the launched stack, ``rospomdp demo --ros`` (which roslaunches it)
reaches the goal in both worlds, and stopping the launch leaves no process behind."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
if shutil.which("roslaunch") is None:
    pytest.skip("roslaunch not installed (python3-roslaunch)", allow_module_level=True)

from rospomdp.execution.dispatcher import DispatcherExecutor  # noqa: E402
from rospomdp.ros.launch import ROS_PACKAGES, launch_armadillo, package_path  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
ARMADILLO = ROOT / "examples" / "armadillo"
CLI = [str(Path(sys.executable).parent / "rospomdp")]


@pytest.fixture(scope="module")
def compiled():
    from rospomdp.execution.session import compile_path

    return compile_path(ARMADILLO)


def _processes_of(home: str) -> list[int]:
    """Pids of live processes whose environment has ``ROS_HOME=home`` (everything a launch
    started: roslaunch, rosmaster, rosout, the nodes, the dispatcher's call keeper)."""
    marker = f"ROS_HOME={home}".encode()
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if marker in (d / "environ").read_bytes().split(b"\0"):
                state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z":
                    out.append(int(d.name))
        except OSError:
            continue
    return out


def test_packages_are_found_and_carry_the_project_version():
    """rospkg (what rospack and roslaunch use) finds both packages on the path
    ``launch_armadillo`` sets, and their versions are pyproject.toml's."""
    import rospkg

    rp = rospkg.RosPack(ros_paths=package_path(ARMADILLO).split(os.pathsep))
    assert Path(rp.get_path("rospomdp")) == ROS_PACKAGES / "rospomdp"
    assert Path(rp.get_path("rospomdp_armadillo")) == ARMADILLO / "ros"
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    for pkg in ("rospomdp", "rospomdp_armadillo"):
        manifest = rp.get_manifest(pkg)
        assert manifest.version == version, pkg
    for node in (ROS_PACKAGES / "rospomdp" / "nodes" / "dispatcher", ARMADILLO / "ros" / "robot_node.py"):  # fmt: skip
        assert os.access(node, os.X_OK), f"{node} must be executable for roslaunch to find it"


def test_roslaunch_of_the_example_reaches_the_goal(compiled, tmp_path):
    """``roslaunch rospomdp_armadillo armadillo.launch``: the settings are on the parameter
    server and in effect (port, world, per-action deadline, trace file), POMCP reaches the
    goal through the launched dispatcher and robot, and stopping the launch ends every
    process it started."""
    import rosgraph

    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import run_one
    from rospomdp.solvers.base import PomcpConfig, SolverConfig

    trace = tmp_path / "trace.jsonl"
    stack = launch_armadillo(ARMADILLO, world=2, seed=2, trace=trace,
                             timeouts={"pick_unknown": 13.5})  # fmt: skip
    try:
        pids = _processes_of(stack.home)
        assert len(pids) >= 6, pids  # roslaunch, rosmaster, rosout, robot, dispatcher, keeper
        master = rosgraph.Master("/pytest_params", master_uri=stack.master_uri)
        port = int(stack.url.rsplit(":", 1)[1])
        assert master.getParam("/rospomdp_dispatcher/port") == port
        assert master.getParam("/rospomdp_dispatcher/timeouts") == {"pick_unknown": 13.5}
        assert master.getParam("/armadillo_sim/world") == 2
        assert master.getParam("/armadillo_sim/trace") == str(trace)
        with DispatcherExecutor.for_model(stack.url, compiled.model) as ex:
            result = run_one(
                compiled,
                "pomcp",
                # as test_planner_ros's world-2 run, which reaches the goal
                SolverConfig(
                    sims_per_move=5000,
                    time_per_move=None,
                    seed=2,
                    pomcp=PomcpConfig(candidates="state"),
                ),
                EpisodeConfig(seed=2, max_steps=25),
                executor=ex,
            )
            assert ex.welcome["limits"]["pick_unknown"][0] == 13.5  # the deadline from rosparam
        assert result.reached_goal, result.reason
        robot = [json.loads(line) for line in trace.read_text().splitlines()]
        assert robot and robot[-1]["done"] is True  # the robot's true world reached the goal
        assert [r.action for r in result.records] == [r["action"] for r in robot]
    finally:
        stack.stop()
    deadline = time.monotonic() + 20
    while (left := [p for p in pids if p in _processes_of(stack.home)]) and time.monotonic() < deadline:  # fmt: skip
        time.sleep(0.1)
    assert left == []
    assert not Path(stack.home).exists()


def test_a_bad_rosparam_value_is_named(tmp_path):
    """A launch argument the dispatcher would refuse as a flag ends the launch, naming it."""
    from rospomdp.ros.launch import LaunchError

    with pytest.raises(LaunchError, match=r"--timeout pick_unkown=5: no action 'pick_unkown'.*"
                                          r"did you mean 'pick_unknown'"):  # fmt: skip
        launch_armadillo(ARMADILLO, world=1, timeouts={"pick_unkown": 5}, timeout=60)


@pytest.mark.slow  # two demos through roslaunch: about 40 s each
@pytest.mark.parametrize("world", [1, 2])
def test_demo_ros_reaches_the_goal_with_navigation_as_an_action(tmp_path, world):
    """``rospomdp demo --ros --ros-actions --world N --bag run.bag`` from another directory:
    roslaunch starts the stack, navigation runs as an actionlib server with PLP durations and
    feedback, the episode reaches the goal (exit code 0), and the bag has all of it."""
    env = dict(os.environ)
    for k in ("ROS_MASTER_URI", "ROS_HOME"):
        env.pop(k, None)
    log = tmp_path / "ep.jsonl"
    r = subprocess.run(
        [*CLI, "demo", "--ros", "--ros-actions", "--world", str(world), "--seed", str(world),
         "--solver", "despot", "--sims", "2500", "--max-steps", "40", "--log", str(log),
         "--bag", "run.bag"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=400,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "roslaunch rospomdp_armadillo armadillo.launch" in r.stderr
    assert re.search(r"goal (reached|believed)", r.stdout), r.stdout[-2000:]
    steps = [json.loads(x) for x in log.read_text().splitlines()]
    navs = [s for s in steps if s.get("type") == "step" and s["action"].startswith("robot_nav")]
    assert navs and all(s["duration"] > 0.5 for s in navs if s["observation"] != "invalid")
    # --bag: armadillo.launch's rosbag record has the whole episode
    import rosbag

    assert "recorded the episode in run.bag" in r.stderr
    with rosbag.Bag(str(tmp_path / "run.bag")) as bag:
        actions = [
            json.loads(m.data)["action"] for _, m, _ in bag.read_messages("/rospomdp/action")
        ]
        beliefs = list(bag.read_messages("/rospomdp/belief"))
    done = [s["action"] for s in steps if s.get("type") == "step"]
    assert actions == done and len(beliefs) == len(done) + 1
