"""Real ROS for the tests: one rosmaster per session on a free loopback port, one rospy node in
the pytest process (init_node runs once per process), and test services served by that node.

The dispatcher under test always runs as a child process under /usr/bin/python3 with only
``src`` on PYTHONPATH, as on a robot.
"""

from __future__ import annotations

import logging
import os
import shutil
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("rosgraph")
pytest.importorskip("std_srvs.srv")
if shutil.which("rosmaster") is None:
    pytest.skip("rosmaster not installed", allow_module_level=True)

from rospomdp.ros.launch import RosMaster, start_dispatcher

DATA = Path(__file__).parent / "data"
FAULTS = DATA / "faults.yaml"


@pytest.fixture(scope="session")
def ros_master():
    master = RosMaster.start()
    os.environ.update(ROS_MASTER_URI=master.uri, ROS_IP="127.0.0.1", ROS_HOME=master.home)
    os.environ.pop("ROS_HOSTNAME", None)
    yield master
    master.stop()
    shutil.rmtree(master.home, ignore_errors=True)


@pytest.fixture(scope="session")
def ros_node(ros_master):
    import rospy

    root = logging.getLogger()
    level, handlers = root.level, list(root.handlers)
    rospy.init_node("pytest_node", anonymous=True, disable_signals=True)
    # init_node loads rosgraph's logging config (root at INFO, a file handler): put the root
    # logger back so tests that run after these see the logging they expect
    root.setLevel(level)
    root.handlers[:] = handlers
    yield rospy
    rospy.signal_shutdown("end of tests")


class FaultServices:
    """The services the fault mapping calls, served by the pytest process's node."""

    def __init__(self, rospy, tmp: Path):
        from std_srvs.srv import (
            Empty,
            EmptyResponse,
            SetBool,
            SetBoolResponse,
            Trigger,
            TriggerResponse,
        )

        from rospomdp.ros.srvgen import generate_srv_modules

        generate_srv_modules({"rospomdp_test/Skill": str(DATA / "Skill.srv")}, tmp)
        from rospomdp_test.srv import Skill, SkillResponse

        self.calls: dict[str, int] = {}
        self.echo_value = "success"
        self.trigger_value = True
        self.release = threading.Event()
        self._lock = threading.Lock()

        def count(name: str) -> None:
            with self._lock:
                self.calls[name] = self.calls.get(name, 0) + 1

        def ok(req):
            count("ok")
            return SkillResponse("success" if req.a == "apple" else "failure")

        def named(req):
            count("named")
            return SkillResponse("success")

        def boom(req):
            count("raise")
            raise RuntimeError("boom in the skill")

        def hang(req):
            count("hang")
            self.release.wait(30)
            return SkillResponse("success")

        def echo(req):
            count("echo")
            return SkillResponse(self.echo_value)

        def slow(req):
            count("slow")
            time.sleep(1.5)
            return SkillResponse("success")

        def trigger(req):
            count("trigger")
            return TriggerResponse(self.trigger_value, "done")

        def empty(req):
            count("empty")
            return EmptyResponse()

        def setbool(req):
            count("setbool")
            return SetBoolResponse(bool(req.data), "echo")

        self.services = [
            rospy.Service("/t/empty", Empty, empty),
            rospy.Service("/t/setbool", SetBool, setbool),
            rospy.Service("/t/ok", Skill, ok),
            rospy.Service("/t/named_pear", Skill, named),
            rospy.Service("/t/raise", Skill, boom),
            rospy.Service("/t/hang", Skill, hang),
            rospy.Service("/t/echo", Skill, echo),
            rospy.Service("/t/slow", Skill, slow),
            rospy.Service("/t/trigger", Trigger, trigger),
        ]


@pytest.fixture(scope="session")
def services(ros_node, tmp_path_factory):
    s = FaultServices(ros_node, tmp_path_factory.mktemp("srv"))
    yield s
    s.release.set()


@pytest.fixture(scope="session")
def shared_dispatcher(ros_master, services, tmp_path_factory):
    """One dispatcher on the fault mapping for every test that does not stop or reconfigure it."""
    child = start_dispatcher(ros_master, FAULTS, logdir=tmp_path_factory.mktemp("shared"))
    yield child
    child.stop()


@pytest.fixture
def dispatcher(ros_master, services, tmp_path, shared_dispatcher):
    """Start a dispatcher on the fault mapping (function-scoped); yields a factory."""
    started = []

    def start(**kw):
        if not kw:
            return shared_dispatcher
        kw.setdefault("logdir", tmp_path)
        child = start_dispatcher(ros_master, kw.pop("mapping", FAULTS), **kw)
        started.append(child)
        return child

    yield start
    for c in started:
        c.stop()
