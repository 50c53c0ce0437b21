"""The planner's episode on ROS topics (``rospomdp.ros.topics``): what ``rostopic echo`` and
``rosbag record`` show of a run, against a real rosmaster, real subscribers and Debian's
``rosbag record``; and the planner loads rospy only when asked to publish."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
ARMADILLO = ROOT / "examples" / "armadillo"
CLI = [str(Path(sys.executable).parent / "rospomdp")]
TOPICS = ["/rospomdp/belief", "/rospomdp/action", "/rospomdp/observation", "/rospomdp/events"]


def _wait(pred, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not within {timeout:g} s")
        time.sleep(0.05)


def test_planner_imports_no_ros_unless_asked():
    code = (
        "import sys, rospomdp.cli.app, rospomdp.cli.plan, rospomdp.execution.session; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('rospy', 'rosgraph', 'std_msgs') "
        "or m == 'rospomdp.ros.topics']; print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_episode_on_topics_and_rostopic_echo(ros_node, ros_master):
    """A simulated episode published from this process's node: a subscriber gets every
    action (in order, before its step), one belief per decision plus the final one with every
    ground fluent, each step on /rospomdp/observation and the header and end on
    /rospomdp/events; ``rostopic echo`` of the latched belief shows the final belief."""
    from std_msgs.msg import String

    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.ros.topics import TopicPublisher
    from rospomdp.solvers.base import SolverConfig

    rospy = ros_node
    got: dict[str, list[dict]] = {t: [] for t in TOPICS}
    lock = threading.Lock()

    def cb(topic):
        def f(msg):
            with lock:
                body = json.loads(msg.data)
                got[topic].append(body)

        return f

    subs = [rospy.Subscriber(t, String, cb(t)) for t in TOPICS]
    compiled = compile_path(ARMADILLO)
    pub = TopicPublisher().start()
    try:
        _wait(lambda: all(p.get_num_connections() >= 1 for p in pub._pubs.values()), 10,
              "the subscribers connected")  # fmt: skip
        result = run_one(
            compiled,
            "pomcp",
            SolverConfig(sims_per_move=2000, time_per_move=None, seed=1),
            EpisodeConfig(seed=1, max_steps=30),
            world=1,
            observer=pub,
        )
        n = result.steps
        _wait(lambda: len(got["/rospomdp/belief"]) == n + 1 and len(got["/rospomdp/events"]) >= 2
              and len(got["/rospomdp/observation"]) == n, 10, "every message")  # fmt: skip
        echo = subprocess.run(
            ["rostopic", "echo", "-n", "1", "/rospomdp/belief"],
            env=ros_master.env(), capture_output=True, text=True, timeout=30,
        )  # fmt: skip
    finally:
        pub.close()
        for s in subs:
            s.unregister()
    assert result.reached_goal and not rospy.is_shutdown()  # the test's node is not ended
    episode = got["/rospomdp/events"][0]["episode"]
    assert got["/rospomdp/events"][0]["type"] == "header"
    assert got["/rospomdp/events"][-1]["type"] == "end"
    assert got["/rospomdp/events"][-1]["steps"] == n
    actions = got["/rospomdp/action"]
    assert [(a["t"], a["action"]) for a in actions] == [(r.t, r.action) for r in result.records]
    steps = got["/rospomdp/observation"]
    assert [(s["action"], s["observation"]) for s in steps] == [
        (r.action, r.observation) for r in result.records
    ]
    beliefs = got["/rospomdp/belief"]
    assert [b["t"] for b in beliefs] == list(range(n)) + [n]
    names = compiled.model.grounding.state.keys
    assert len(beliefs[0]["marginals"]) == len(names)
    assert beliefs[0]["marginals"]["object_at(can,corridor)"] == pytest.approx(0.6, abs=0.15)
    assert beliefs[-1]["goal_probability"] == 1.0
    assert all(m["episode"] == episode for body in got.values() for m in body)
    # the action of step t is out before its step (a long skill is visible while it runs);
    # seq is the publication order across topics (the arrival order across topics is not)
    for t in range(n):
        assert beliefs[t]["seq"] < actions[t]["seq"] < steps[t]["seq"] < beliefs[t + 1]["seq"]
    seqs = sorted(m["seq"] for body in got.values() for m in body)
    assert seqs == list(range(1, len(seqs) + 1))  # every message numbered once, none lost
    assert echo.returncode == 0, echo.stderr
    shown = json.loads(yaml.safe_load(echo.stdout.split("\n---", 1)[0])["data"])
    assert shown["t"] == n and shown["goal_probability"] == 1.0


@pytest.mark.skipif(shutil.which("rosbag") is None, reason="rosbag not installed")
@pytest.mark.parametrize("recorder", ["rosbag record", "launch bag:="])
def test_rosbag_record_of_a_run_through_ros(tmp_path, recorder):
    """``rosbag record`` (run by hand, or by armadillo.launch's ``bag`` argument) of
    ``rospomdp run --executor tcp://... --ros-topics`` against the roslaunch'ed example, read
    back with the rosbag Python API: the bag has the belief and action topics, with exactly
    the episode log's actions and one belief per decision."""
    import rosbag
    import rosgraph

    from rospomdp.ros.launch import launch_armadillo

    bag_path = tmp_path / "run.bag"
    log = tmp_path / "ep.jsonl"
    by_launch = recorder.startswith("launch")
    err = ""
    with launch_armadillo(ARMADILLO, world=1, seed=1, bag=bag_path if by_launch else None) as stack:
        env = stack.env()
        rec = None
        if not by_launch:
            rec = subprocess.Popen(["rosbag", "record", "-O", str(bag_path), *TOPICS], env=env,
                                   cwd=tmp_path, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.PIPE, start_new_session=True, text=True)  # fmt: skip
        try:
            master = rosgraph.Master("/pytest_bag", master_uri=stack.master_uri)

            def recording() -> bool:
                subs = dict((t, n) for t, n in master.getSystemState()[1])
                return all(subs.get(t) for t in TOPICS)

            _wait(recording, 30, "rosbag record subscribed")
            r = subprocess.run(
                [*CLI, "run", str(ARMADILLO), "--executor", stack.url, "--ros-topics",
                 "--log", str(log), "--seed", "1", "--sims", "5000", "--candidates", "state",
                 "--max-steps", "25"],
                env=env, capture_output=True, text=True, timeout=300,
            )  # fmt: skip
            assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
            assert "publishing on /rospomdp/{belief,action,observation,events}" in r.stderr
        finally:
            if rec is not None:
                os.killpg(rec.pid, signal.SIGINT)  # rosbag closes the bag on SIGINT
                _, err = rec.communicate(timeout=30)
    assert bag_path.exists(), err
    records = [json.loads(x) for x in log.read_text().splitlines()]
    steps = [x for x in records if x["type"] == "step"]
    with rosbag.Bag(str(bag_path)) as bag:
        info = bag.get_type_and_topic_info().topics
        msgs: dict[str, list[dict]] = {t: [] for t in TOPICS}
        for topic, msg, _ in bag.read_messages(topics=TOPICS):
            msgs[topic].append(json.loads(msg.data))
    assert {"/rospomdp/belief", "/rospomdp/action"} <= set(info)
    assert info["/rospomdp/belief"].msg_type == "std_msgs/String"
    assert [m["action"] for m in msgs["/rospomdp/action"]] == [s["action"] for s in steps]
    assert [m["observation"] for m in msgs["/rospomdp/observation"]] == [
        s["observation"] for s in steps
    ]
    assert len(msgs["/rospomdp/belief"]) == len(steps) + 1
    assert msgs["/rospomdp/belief"][-1]["goal_probability"] >= 0.99
    kinds = [m["type"] for m in msgs["/rospomdp/events"]]
    assert kinds[0] == "header" and kinds[-1] == "end" and "event" in kinds  # 'sent' events


def test_ros_topics_without_a_master_is_one_error_line(tmp_path):
    """``--ros-topics`` with no ROS master at ROS_MASTER_URI: an error that says where it
    looked and what to do, before any action runs (rospy's init_node would block forever)."""
    from rospomdp.ros.launch import free_port

    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{free_port()}")
    r = subprocess.run(
        [*CLI, "run", str(ARMADILLO), "--ros-topics", "--sims", "50", "--max-steps", "2"],
        env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode != 0 and r.stdout.strip() == ""
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("error: no ROS master at http://127.0.0.1:") and "roscore" in last
