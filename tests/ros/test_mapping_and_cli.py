"""The mapping file's checks, the dispatcher command's exit codes, and frames on a raw socket."""

from __future__ import annotations

import json
import subprocess
import time

import pytest

from rospomdp.execution.dispatcher import DispatcherExecutor
from rospomdp.execution.executor import ActionCall
from rospomdp.ros.launch import SYSTEM_PYTHON, free_port
from rospomdp.ros.mapping import MappingError, load_mapping

from .conftest import DATA, FAULTS
from .test_dispatcher_faults import SYMBOLS, _raw_session

pytestmark = pytest.mark.ros

GOOD = {
    "version": 1,
    "actions": {
        "pick": {
            "params": {"robot": "robot", "obj": "obj"},
            "service": "/pick_{obj}",
            "type": "std_srvs/Trigger",
            "response": {"field": "success", "values": {"true": "success"}},
        }
    },
}


def _write(tmp_path, doc, name="m.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def test_json_and_yaml_mappings_load(tmp_path):
    m = load_mapping(_write(tmp_path, GOOD))
    spec, binding = m.check_call("pick", ["armadillo", "can"])
    assert spec.service_name(binding) == "/pick_can" and spec.timeout == 60.0
    m = load_mapping(FAULTS)
    assert m.model == "faults" and m.srv_files["rospomdp_test/Skill"] == str(DATA / "Skill.srv")
    assert m.actions["hangs"].timeout == 1.0 and m.actions["ok"].wait == 1.0


@pytest.mark.parametrize(
    "edit, where, words",
    [
        (lambda d: d["actions"]["pick"].update(servce="/x"), "actions.pick.servce",
         "did you mean 'service'"),
        (lambda d: d["actions"]["pick"].update(service="/pick_{objj}"), "actions.pick.service",
         "did you mean 'obj'"),
        (lambda d: d["actions"]["pick"].update(type="Trigger"), "actions.pick.type", "package/Name"),
        (lambda d: d["actions"]["pick"].update(timeout=-3), "actions.pick.timeout", "positive"),
        (lambda d: d["actions"]["pick"].update(response={}), "actions.pick.response", "'field'"),
        (lambda d: d["actions"]["pick"].update(on_interrupt="again"), "actions.pick.on_interrupt",
         "report, retry"),
        (lambda d: d.update(version=2), "version", "not supported"),
        (lambda d: d.update(srv={"p/Q": "missing.srv"}), "srv.p/Q", "no .srv file"),
        (lambda d: d.update(objects={"obj": ["a b"]}), "objects.obj[0]", "plain name"),
        (lambda d: d.update(actions={}), "actions", "names no action"),
    ],
)  # fmt: skip
def test_mapping_errors_name_the_key(tmp_path, edit, where, words):
    doc = json.loads(json.dumps(GOOD))
    edit(doc)
    with pytest.raises(MappingError) as e:
        load_mapping(_write(tmp_path, doc))
    assert e.value.src.construct == where and words in str(e.value), str(e.value)
    assert str(tmp_path / "m.json") in str(e.value)


def test_mapping_syntax_errors_have_a_line(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text("version: 1\nactions:\n  pick: [unclosed\n")
    with pytest.raises(MappingError) as e:
        load_mapping(p)
    assert e.value.src.line is not None and "not valid YAML" in str(e.value)
    with pytest.raises(MappingError, match="unknown mapping format"):
        load_mapping(_write(tmp_path, GOOD, "m.txt"))


def _run_cli(ros_master, *args, timeout=30, env_extra=None):
    env = ros_master.env()
    env.update(env_extra or {})
    cmd = [SYSTEM_PYTHON, "-m", "rospomdp.ros", *args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)


def test_cli_bad_mapping_exits_2(ros_master, tmp_path):
    doc = json.loads(json.dumps(GOOD))
    doc["actions"]["pick"]["servce"] = "/x"
    r = _run_cli(ros_master, "--mapping", str(_write(tmp_path, doc)), "--port", str(free_port()))
    assert r.returncode == 2 and "did you mean 'service'" in r.stderr


def test_cli_wrong_response_field_fails_at_start(ros_master, tmp_path):
    doc = json.loads(json.dumps(GOOD))
    doc["actions"]["pick"]["response"] = {"field": "succes"}
    r = _run_cli(ros_master, "--mapping", str(_write(tmp_path, doc)), "--port", str(free_port()))
    assert r.returncode == 2 and "response field 'succes' is not in std_srvs/Trigger" in r.stderr
    assert "success, message" in r.stderr


def test_cli_wrong_action_feedback_field_fails_at_start(ros_master, tmp_path):
    """Action entries are checked at start too: goal, result and feedback fields."""
    doc = {
        "version": 1,
        "action_files": {"rospomdp_acttest/Move": str(DATA / "Move.action")},
        "actions": {
            "move": {
                "action_server": "/t/move",
                "type": "rospomdp_acttest/Move",
                "request": {"target": "x"},
                "response": {"field": "result"},
                "feedback": "progres",
            }
        },
    }
    r = _run_cli(ros_master, "--mapping", str(_write(tmp_path, doc)), "--port", str(free_port()))
    assert r.returncode == 2, r.stderr
    assert "feedback field 'progres' is not in rospomdp_acttest/Move" in r.stderr
    assert "(fields: progress)" in r.stderr


def test_cli_scaffold_actions(tmp_path):
    from pathlib import Path

    from rospomdp.cli import main

    model = str(Path(__file__).resolve().parents[2] / "examples" / "armadillo")
    out = tmp_path / "s"
    assert main(["ros", "scaffold", model, str(out), "--actions",
                 "robot_navigation,push_button"]) == 0  # fmt: skip
    m = load_mapping(out / "mapping.yaml")
    kinds = {a: s.kind for a, s in m.actions.items()}
    assert kinds["robot_navigation"] == kinds["push_button"] == "action"
    assert kinds["sense_object"] == "service"
    assert sorted(p.name for p in (out / "action").iterdir()) == [
        "push_button.action", "robot_navigation.action"
    ]  # fmt: skip
    assert main(["ros", "scaffold", model, str(out), "--actions", "nope"]) != 0


def test_cli_without_master_exits_3(ros_master, tmp_path):
    dead = f"http://127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    r = _run_cli(ros_master, "--mapping", str(FAULTS), "--master-wait", "0.5",
                 env_extra={"ROS_MASTER_URI": dead})  # fmt: skip
    assert r.returncode == 3 and f"no ROS master at {dead}" in r.stderr
    assert time.monotonic() - t0 < 20


def test_std_srvs_empty_and_constant_request_fields(dispatcher, services):
    d = dispatcher()
    syms = {**SYMBOLS, "empty": ("failure", "success"), "setbool": ("failure", "success")}
    with DispatcherExecutor(d.info["url"], model_name="faults", observations=syms) as ex:
        assert ex.execute(ActionCall("empty", ())).observation == "success"
        assert ex.execute(ActionCall("setbool", ())).observation == "success"  # data: true sent
    assert services.calls["empty"] >= 1 and services.calls["setbool"] >= 1


def test_ping_and_cancel_on_a_raw_session(dispatcher, services):
    services.release.clear()  # /t/hang blocks until this test sets it
    d = dispatcher()
    s, r = _raw_session(int(d.info["port"]))
    s.sendall(b'{"v":1,"type":"ping","t":5}\n')
    assert r.read(5) == {"v": 1, "type": "pong", "t": 5}
    s.sendall(
        b'{"v":1,"type":"execute","id":"c1","action":"hangs","args":["apple"],"timeout":20}\n'
    )
    time.sleep(0.3)
    s.sendall(b'{"v":1,"type":"ping"}\n')  # answered while the skill hangs
    assert r.read(5)["type"] == "pong"
    s.sendall(b'{"v":1,"type":"cancel","id":"c1"}\n')
    msg = r.read(5)
    assert msg["type"] == "result" and msg["id"] == "c1" and msg["status"] == "cancelled"
    s.sendall(b'{"v":1,"type":"execute","id":"c1","action":"hangs","args":["apple"]}\n')
    msg = r.read(5)  # replayed, not run again
    assert msg["status"] == "cancelled" and msg["replayed"] is True
    s.close()
    services.release.set()


def test_handshake_must_come_first(dispatcher):
    import socket

    from rospomdp.protocol.wire import FrameReader

    d = dispatcher()
    s = socket.create_connection(("127.0.0.1", int(d.info["port"])), timeout=5)
    s.sendall(b'{"v":1,"type":"execute","id":"x","action":"ok","args":["apple"]}\n')
    msg = FrameReader(s).read(5)
    assert msg["type"] == "error" and msg["code"] == "handshake"
    s.close()


def test_dispatcher_whose_node_is_replaced_exits_with_the_reason(dispatcher):
    """ROS shuts a node down when another registers under its name; the dispatcher must not
    keep serving with a dead node (every call would be 'unavailable')."""
    first = dispatcher(node_name="twin_dispatcher")
    dispatcher(node_name="twin_dispatcher")
    first.proc.wait(15)
    assert first.proc.returncode == 5
    deadline = time.monotonic() + 5
    while "the ROS node was shut down" not in first.output() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert "new node registered with same name" in first.output()


def test_legacy_listener_serves_the_original_protocol(dispatcher, services):
    """Our dispatcher with --legacy-port answers an original-protocol client: the bytes of the
    original request format in, ``name:<the original Solver's word>`` out (``true`` for
    success, ``false`` for failure, whatever the service's raw value), one connection each."""
    import socket

    from rospomdp.protocol import legacy

    lport = free_port()
    d = dispatcher(extra_args=["--legacy-port", str(lport)])
    assert d.alive()
    # the exact bytes the original Java client sent
    with socket.create_connection(("127.0.0.1", lport), timeout=10) as s:
        s.sendall(b"ok,apple\0")
        answer = b""
        while chunk := s.recv(100):
            answer += chunk
    assert answer == b"ok:true"
    assert legacy.call("127.0.0.1", lport, "ok", ["pear"], 10) == "false"
    assert legacy.call("127.0.0.1", lport, "raises", ["pear"], 10) == "-1"  # no observation
    assert legacy.call("127.0.0.1", lport, "rm_rf", ["pear"], 10) == "-1"  # not mapped
    syms = {"ok": ("failure", "success")}
    with DispatcherExecutor(f"legacy://127.0.0.1:{lport}", observations=syms) as ex:
        assert ex.execute(ActionCall("ok", ("apple",))).observation == "success"
        o = ex.execute(ActionCall("ok", ("banana",)))  # refused by the mapping's objects
        assert o.status == "error" and "no observation" in o.detail


def test_arguments_that_break_the_service_name_are_refused(tmp_path):
    m = load_mapping(_write(tmp_path, GOOD))
    with pytest.raises(ValueError, match="not a valid ROS name"):
        m.check_call("pick", ["armadillo", "can.v2"])  # a plain name, but not in a ROS name


def test_json_mapping_under_system_python(dispatcher, tmp_path):
    """The stdlib-only path: a .json mapping (no PyYAML involved) served by /usr/bin/python3."""
    import yaml

    doc = yaml.safe_load(FAULTS.read_text())
    doc["srv"] = {t: str((FAULTS.parent / p).resolve()) for t, p in doc["srv"].items()}
    doc["model_hash"] = "abc123"
    p = _write(tmp_path, doc, "faults.json")
    d = dispatcher(mapping=p)
    with DispatcherExecutor(d.info["url"], model_name="faults", model_hash="abc123",
                            observations=SYMBOLS) as ex:  # fmt: skip
        assert ex.execute(ActionCall("ok", ("apple",))).observation == "success"
    with DispatcherExecutor(d.info["url"], model_name="faults", model_hash="other") as ex:
        o = ex.execute(ActionCall("ok", ("apple",)))
        assert o.status == "stopped" and "model hash other differs" in o.detail
