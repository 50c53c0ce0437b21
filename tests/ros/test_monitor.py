"""Monitoring from the PLP through real ROS: the runtime monitor (a skill still running past its
PLP runtime's quantile is stopped and read as the PLP's failure), the progress monitor (a
stalled progress-measure topic is flagged), and topic-backed Detect skills. The robot node,
the dispatcher and its call keeper are child processes; the topics and action servers are
real."""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import pytest

from rospomdp.execution.dispatcher import DispatcherExecutor, model_observations
from rospomdp.execution.executor import ActionCall, monitor_events
from rospomdp.ros.launch import start_dispatcher, start_robot
from rospomdp.ros.mapping import MappingError, load_mapping, parse_mapping

pytest.importorskip("actionlib")

pytestmark = pytest.mark.ros

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
ARMADILLO = EXAMPLES / "armadillo"
PATROL = EXAMPLES / "patrol"


def scaled_copy(mapping: Path, out: Path, scale: float) -> Path:
    """``mapping`` as JSON in ``out`` with every runtime limit times ``scale`` (for a robot
    node run with ``--time-scale scale``) and its type files made absolute."""
    import yaml

    doc = yaml.safe_load(mapping.read_text())
    for key in ("srv", "action_files"):
        for t, f in (doc.get(key) or {}).items():
            doc[key][t] = str((mapping.parent / f).resolve())
    for a in doc["actions"].values():
        mon = a.get("monitor") or {}
        if "runtime_limit" in mon:
            mon["runtime_limit"] = mon["runtime_limit"] * scale
    out.write_text(json.dumps(doc))
    return out


# ---- the quantile, model side -----------------------------------------------------------
@pytest.mark.parametrize(
    "kind,a,b,dist",
    [
        ("uniform", 10.0, 20.0, lambda st: st.uniform(10, 10)),
        ("normal", 8.0, 4.0, lambda st: st.norm(8, 2)),
        ("gamma", 2.5, 3.0, lambda st: st.gamma(2.5, scale=3.0)),
        ("gamma", 0.4, 1.0, lambda st: st.gamma(0.4, scale=1.0)),
        ("exp", 0.5, 0.0, lambda st: st.expon(scale=2.0)),
    ],
)
def test_runtime_quantile_of_every_family_agrees_with_scipy(kind, a, b, dist):
    st = pytest.importorskip("scipy.stats")
    from rospomdp.ros.scaffold import quantile

    for q in (0.5, 0.9, 0.99, 0.999):
        assert quantile(kind, a, b, q) == pytest.approx(float(dist(st).ppf(q)), rel=1e-9)
    with pytest.raises(ValueError, match="in \\(0, 1\\)"):
        quantile(kind, a, b, 1.0)


def test_example_mappings_carry_the_plps_runtime_quantiles():
    """Every monitored entry of the example mappings is the 0.99 quantile of its PLP runtime
    (scaffold's computation) and overruns into the PLP's failure symbol."""
    from rospomdp.io.loader import load_model
    from rospomdp.ros.scaffold import failure_symbol, runtime_limit

    checked = 0
    for model_dir, mapping in (
        (ARMADILLO, ARMADILLO / "ros" / "mapping_action.yaml"),
        (PATROL, PATROL / "ros" / "mapping.yaml"),
    ):
        model = load_model(model_dir)
        for spec in load_mapping(mapping).actions.values():
            if spec.runtime_limit is None:
                continue
            a = model.actions[spec.name]
            assert spec.runtime_limit == pytest.approx(runtime_limit(model, a, 0.99)), spec.name
            assert spec.on_overrun == failure_symbol(model, a) == "failure"
            checked += 1
    assert checked == 3


def test_scaffold_writes_the_monitors_with_the_asked_quantile(tmp_path, capsys):
    """``rospomdp ros scaffold --runtime-quantile 0.5``: navigate (uniform 10..20 s) stops
    at 15 s, its progress measure (frequency 2) becomes a 0.5 s topic; a service entry's
    monitor is only a comment (a service call cannot be stopped)."""
    from rospomdp.cli.app import main

    assert main(["ros", "scaffold", str(PATROL), str(tmp_path / "g"), "--actions",
                 "navigate,guard", "--runtime-quantile", "0.5"]) == 0  # fmt: skip
    m = load_mapping(tmp_path / "g" / "mapping.yaml")
    nav, guard = m.actions["navigate"], m.actions["guard"]
    assert (nav.runtime_limit, nav.on_overrun) == (15.0, "failure")
    assert nav.progress is not None and nav.progress.period == 0.5
    assert nav.progress.topic == "/navigate/progress"
    assert guard.runtime_limit == 120.0 and guard.progress is None  # max(90, 120)
    assert m.actions["localize"].runtime_limit is None
    text = (tmp_path / "g" / "mapping.yaml").read_text()
    assert (
        '# (a service cannot be stopped) monitor: {runtime_limit: 5, on_overrun: "failure"}' in text
    )
    assert main(["ros", "scaffold", str(PATROL), str(tmp_path / "h"),
                 "--runtime-quantile", "1"]) == 2  # fmt: skip
    assert "--runtime-quantile must be in (0, 1)" in capsys.readouterr().err


@pytest.mark.parametrize(
    "body,where",
    [
        ({"monitor": {"runtime_limit": 3}}, "actions.a.monitor.on_overrun"),
        ({"monitor": {"on_overrun": "failure"}}, "actions.a.monitor.runtime_limit"),
        ({"monitor": {"runtime_limit": -1, "on_overrun": "failure"}}, "monitor.runtime_limit"),
        ({"monitor": {"progress": {"topic": "/p", "type": "std_msgs/Float32"}}},
         "monitor.progress.period"),
        ({"monitor": {"progres": {}}}, "actions.a.monitor.progres"),
        ({"condition": {"field": "data", "equals": True}}, "actions.a.condition"),
    ],
)  # fmt: skip
def test_mapping_checks_monitor_entries(body, where):
    doc = {"actions": {"a": {"service": "/a", "type": "std_srvs/Trigger",
                             "response": {"field": "success"}, **body}}}  # fmt: skip
    with pytest.raises(MappingError) as e:
        parse_mapping(doc, Path("m.yaml"))
    assert where in str(e.value)


@pytest.mark.parametrize(
    "body,where",
    [
        ({"response": {"constant": "detected"}}, "actions.d.on_timeout"),
        ({"on_timeout": "not_detected", "response": {"field": "data"}}, "actions.d.response"),
        ({"on_timeout": "not_detected", "response": {"constant": "detected"}},
         "actions.d.condition"),
        ({"on_timeout": "no", "response": {"constant": "yes"}, "condition": {"field": "data"}},
         "actions.d.condition"),
        ({"on_timeout": "no", "response": {"constant": "yes"}, "request": {"x": "1"},
          "condition": {"equals": 1}}, "actions.d.request"),
        ({"on_timeout": "no", "response": {"constant": "yes"},
          "condition": {"field": "data", "min": "high"}}, "actions.d.condition.min"),
    ],
)  # fmt: skip
def test_mapping_checks_topic_entries(body, where):
    doc = {"actions": {"d": {"topic": "/d", "type": "std_msgs/Bool", **body}}}
    with pytest.raises(MappingError) as e:
        parse_mapping(doc, Path("m.yaml"))
    assert where in str(e.value)


# ---- the runtime monitor ----------------------------------------------------------------
def test_overrunning_navigation_is_stopped_at_its_quantile_read_as_failure(
    ros_master, tmp_path, monkeypatch
):
    """The robot is told to make its first navigation goal take 4 x its PLP runtime (20 s x
    0.1 time scale: 8 s). The runtime monitor (limit 20 s x 0.1, + 25 %) preempts it after
    2.5 s; the planner reads the PLP's failure, so its belief keeps the robot where it was
    (its next navigation leaves from the same place), the monitoring event is in the episode
    log, the true state did not change (no trace step), and the episode still reaches the
    goal."""
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.solvers.base import PomcpConfig, SolverConfig

    mapping = scaled_copy(ARMADILLO / "ros" / "mapping_action.yaml", tmp_path / "m.json", 0.1)
    trace = tmp_path / "trace.jsonl"
    monkeypatch.setenv("ROSPOMDP_SIM_OVERRUN", "robot_navigation:1:4")
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=1, logdir=tmp_path,
                        extra_args=["--trace", str(trace), "--mapping", str(mapping),
                                    "--time-scale", "0.1"])  # fmt: skip
    journal = tmp_path / "j.jsonl"
    disp = start_dispatcher(ros_master, mapping, logdir=tmp_path, journal=journal)
    compiled = compile_path(ARMADILLO)
    log_path = tmp_path / "episode.jsonl"
    try:
        with DispatcherExecutor.for_model(disp.info["url"], compiled.model) as ex:
            scfg = SolverConfig(sims_per_move=5000, time_per_move=None, seed=1,
                                pomcp=PomcpConfig(candidates="state"))  # fmt: skip
            r = run_one(compiled, "pomcp", scfg, EpisodeConfig(seed=1, max_steps=30),
                        executor=ex, log_path=log_path)  # fmt: skip
        assert r.reached_goal, r.reason
        records = [json.loads(x) for x in log_path.read_text().splitlines()]
        steps = [s for s in records if s["type"] == "step"]
        navs = [s for s in steps if s["action"].startswith("robot_navigation")
                and s["observation"] != "invalid"]  # fmt: skip
        first = navs[0]
        assert (first["status"], first["observation"]) == ("ok", "failure"), first
        assert "runtime monitor" in first["detail"] and "goal preempted" in first["detail"]
        assert 2.5 <= first["duration"] < 8.0, first["duration"]  # stopped, not waited out
        events = [e for e in records if e["type"] == "event" and e.get("monitor")]
        assert [(e["event"], e["t"], e["step_action"]) for e in events] == [
            ("runtime_overrun", first["t"], first["action"])
        ]
        assert events[0]["limit"] == pytest.approx(2.5)
        origin = first["action"].split(",")[1]
        later = navs[1]["action"].split(",")[1]
        assert later == origin, (first["action"], navs[1]["action"])  # believed still there
        assert wait_until(lambda: "preempted after" in robot.log_path.read_text())
        robot_steps = [json.loads(x)["action"] for x in trace.read_text().splitlines()]
        assert len(robot_steps) == len(steps) - 1  # the preempted goal changed nothing
        assert robot_steps[first["t"]] != first["action"] or navs[1]["t"] == first["t"] + 1
        done = [json.loads(x) for x in journal.read_text().splitlines()]
        mon = [d["response"]["monitor"] for d in done if d.get("event") == "done"
               and "monitor" in d["response"]]  # fmt: skip
        assert [m[0]["event"] for m in mon] == ["runtime_overrun"]
    finally:
        disp.stop()
        robot.stop()


def test_overrunning_service_is_abandoned_at_its_limit_and_read_as_failure(
    ros_master, services, tmp_path
):
    """A service skill (``/t/slow`` answers after 1.5 s) with a 0.4 s runtime limit: the call
    keeper stops waiting at 0.5 s (a service call cannot be stopped; the robot's handler runs
    on) and the outcome is the PLP's failure with a ``runtime_overrun`` event. A limit later
    than the request's own timeout leaves that a plain ``timeout``."""
    from .conftest import DATA

    entry = {"params": {"x": "thing"}, "service": "/t/slow", "type": "rospomdp_test/Skill",
             "request": {"a": "{x}"}, "response": {"field": "result"}}  # fmt: skip
    doc = {
        "version": 1,
        "srv": {"rospomdp_test/Skill": str(DATA / "Skill.srv")},
        "actions": {
            "slow": {**entry, "monitor": {"runtime_limit": 0.4, "on_overrun": "failure"}},
            "slow_late": {**entry, "monitor": {"runtime_limit": 10, "on_overrun": "failure"}},
        },
    }
    path = tmp_path / "slow.json"
    path.write_text(json.dumps(doc))
    disp = start_dispatcher(ros_master, path, logdir=tmp_path)
    syms = {"slow": ("failure", "success"), "slow_late": ("failure", "success")}
    try:
        with DispatcherExecutor(disp.info["url"], observations=syms) as ex:
            o = ex.execute(ActionCall("slow", ("a",)))
            assert (o.status, o.observation) == ("ok", "failure"), o
            assert "the call is abandoned" in o.detail and o.duration < 1.5
            (ev,) = monitor_events(o)
            assert (ev["event"], ev["limit"], ev["runtime_limit"]) == ("runtime_overrun", 0.5, 0.4)
            o = ex.execute(ActionCall("slow_late", ("a",)), timeout=0.5)
            assert (o.status, monitor_events(o)) == ("timeout", []), o
    finally:
        disp.stop()


def wait_until(cond, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return cond()


# ---- the progress monitor ---------------------------------------------------------------
def test_stalled_progress_measure_is_flagged(ros_master, tmp_path, monkeypatch):
    """The patrol rover's navigation publishes its progress measure (period 0.5 s) on
    /patrol/navigate/progress; told to stall its first goal (progress frozen at 0 for its
    2..4 s run), the dispatcher flags it once the topic has not changed for 2 periods. The
    second goal progresses and is not flagged."""
    from rospomdp.io.loader import load_model

    model = load_model(PATROL)
    monkeypatch.setenv("ROSPOMDP_SIM_STALL", "navigate:1")
    mapping = PATROL / "ros" / "mapping.yaml"
    robot = start_robot(ros_master, PATROL, world=1, seed=3, logdir=tmp_path,
                        extra_args=["--time-scale", "0.2"])  # fmt: skip
    disp = start_dispatcher(ros_master, mapping, logdir=tmp_path)
    try:
        with DispatcherExecutor(disp.info["url"], model_name=model.name,
                                observations=model_observations(model)) as ex:  # fmt: skip
            o = ex.execute(ActionCall("navigate", ("rover", "dock", "hall")))
            assert o.status == "ok" and o.observation in ("success", "failure"), o
            (ev,) = monitor_events(o)
            assert (ev["event"], ev["action"], ev["topic"]) == (
                "stalled",
                "navigate",
                "/patrol/navigate/progress",
            )
            assert "no change (at 0.0)" in ev["detail"] or "no message" in ev["detail"]
            assert ev["at"] >= 1.0  # 2 periods of 0.5 s
            back = ("hall", "dock") if o.observation == "success" else ("dock", "lab")
            o2 = ex.execute(ActionCall("navigate", ("rover", *back)))
            assert o2.status == "ok" and o2.observation in ("success", "failure"), o2
            assert monitor_events(o2) == []
        assert "stalled: no" in disp.output() or "stalled: no" in disp.log_path.read_text()
    finally:
        disp.stop()
        robot.stop()


# ---- topic-backed Detect ----------------------------------------------------------------
@pytest.fixture
def detector_dispatcher(ros_master, ros_node, tmp_path):
    doc = {
        "version": 1,
        "actions": {
            "detect": {
                "params": {"room": "room"},
                "topic": "/t/detector/{room}",
                "type": "std_msgs/Bool",
                "condition": {"field": "data", "equals": True},
                "response": {"constant": "detected"},
                "on_timeout": "not_detected",
                "timeout": 1.0,
            },  # fmt: skip
            "level": {
                "topic": "/t/level",
                "type": "std_msgs/Float32",
                "condition": {"field": "data", "min": 0.5, "max": 0.9},
                "response": {"constant": "high"},
                "on_timeout": "low",
                "timeout": 3.0,
            },  # fmt: skip
        },
    }
    path = tmp_path / "detect.json"
    path.write_text(json.dumps(doc))
    child = start_dispatcher(ros_master, path, logdir=tmp_path)
    yield child
    child.stop()


class Publishing:
    """Publishes ``values`` in turn (each 3 times, every 50 ms) until stopped."""

    def __init__(self, rospy, topic: str, cls, values):
        self.pub = rospy.Publisher(topic, cls, queue_size=10)
        self.stop = threading.Event()

        def run():
            while not self.stop.is_set():
                for v in values:
                    for _ in range(3):
                        self.pub.publish(cls(data=v))
                        time.sleep(0.05)

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def close(self):
        self.stop.set()
        self.thread.join(2)
        self.pub.unregister()


def test_detect_topic_detected_and_timed_out(ros_node, detector_dispatcher):
    """A Detect skill backed by a topic: a message satisfying the condition is ``detected``
    (its value is the raw answer); a topic carrying only false is ``not_detected`` once the
    timeout passes; a topic nobody publishes is ``not_detected`` too; a numeric condition
    (0.5 <= data <= 0.9) ignores readings outside its range."""
    from std_msgs.msg import Bool, Float32

    syms = {"detect": ("not_detected", "detected"), "level": ("low", "high")}
    url = detector_dispatcher.info["url"]
    pub = Publishing(ros_node, "/t/detector/hall", Bool, [False, True])
    quiet = Publishing(ros_node, "/t/detector/lab", Bool, [False])
    lvl = Publishing(ros_node, "/t/level", Float32, [0.2, 0.95, 0.7])
    try:
        with DispatcherExecutor(url, observations=syms) as ex:
            o = ex.execute(ActionCall("detect", ("hall",)))
            assert (o.status, o.observation, o.extra.get("raw")) == ("ok", "detected", "true")
            assert o.duration < 1.0
            o = ex.execute(ActionCall("detect", ("lab",)))
            assert (o.status, o.observation) == ("ok", "not_detected"), o
            assert "no message on /t/detector/lab satisfied the condition within 1 s" in o.detail
            assert o.duration >= 1.0
            o = ex.execute(ActionCall("detect", ("dock",)))
            assert (o.observation, o.detail.count("(0 message(s) received)")) == ("not_detected", 1)
            o = ex.execute(ActionCall("level"))
            assert (o.observation, math.isclose(float(o.extra["raw"]), 0.7, rel_tol=1e-6)) == (
                "high",
                True,
            ), o
    finally:
        for p in (pub, quiet, lvl):
            p.close()


@pytest.mark.parametrize(
    "monitor,ok",
    [
        ([{"event": "runtime_overrun", "action": "a", "detail": "d", "limit": 2.5}], True),
        ([{"event": "stalled", "topic": "/p", "at": 1.2}], True),
        ([{"event": "exploded"}], False),
        ([{"detail": "no event"}], False),
        ({"event": "stalled"}, False),
        ([{"event": "stalled", "detail": 3}], False),
        ([{"event": "stalled"}] * 17, False),
    ],
)
def test_result_frames_check_their_monitor_events(monitor, ok):
    from rospomdp.protocol import wire

    frame = wire.encode(wire.result_msg("r1", "ok", "failure", 2.5, monitor=monitor))
    if ok:
        assert wire.decode(frame.rstrip(b"\n"))["monitor"] == monitor
    else:
        with pytest.raises(wire.ProtocolError, match="result 'monitor' must be a list"):
            wire.decode(frame.rstrip(b"\n"))
