"""Each fault injected into a real setup: rosmaster on a free loopback port, rospy services in
this process, the dispatcher as a /usr/bin/python3 child, real TCP from DispatcherExecutor."""

from __future__ import annotations

import json
import socket
import subprocess
import time

import pytest

from rospomdp.execution.dispatcher import DispatcherExecutor
from rospomdp.execution.executor import ActionCall
from rospomdp.ros.launch import SRC, SYSTEM_PYTHON, free_port

from .conftest import FAULTS

pytestmark = pytest.mark.ros

SYMBOLS = {
    name: ("failure", "success")
    for name in (
        "ok", "named", "missing", "missing_as_failure", "raises", "raises_as_failure", "hangs",
        "echo", "strict", "slow", "slow_retry", "trigger",
    )
}  # fmt: skip


@pytest.fixture(autouse=True)
def _hang_until_test_ends(services):
    """/t/hang blocks until the end of the test that called it."""
    services.release.clear()
    yield
    services.release.set()


def executor(url: str, **kw) -> DispatcherExecutor:
    kw.setdefault("model_name", "faults")
    kw.setdefault("observations", SYMBOLS)
    kw.setdefault("retries", 3)
    kw.setdefault("backoff", 0.05)
    kw.setdefault("heartbeat", 0.5)
    kw.setdefault("slack", 5.0)
    return DispatcherExecutor(url, **kw)


def test_round_trip_custom_and_std_types(dispatcher, services):
    d = dispatcher()
    with executor(d.info["url"]) as ex:
        o = ex.execute(ActionCall("ok", ("apple",)), timeout=5)
        assert (o.status, o.observation) == ("ok", "success"), o
        o = ex.execute(ActionCall("ok", ("pear",)), timeout=5)
        assert (o.status, o.observation) == ("ok", "failure"), o
        o = ex.execute(ActionCall("named", ("pear",)), timeout=5)  # service /t/named_pear
        assert (o.status, o.observation) == ("ok", "success"), o
        services.trigger_value = False
        o = ex.execute(ActionCall("trigger", ()), timeout=5)
        assert (o.status, o.observation) == ("ok", "failure"), o
        assert o.extra["raw"] == "false"


def test_service_does_not_exist(dispatcher):
    d = dispatcher()
    with executor(d.info["url"]) as ex:
        o = ex.execute(ActionCall("missing", ("apple",)), timeout=5)
        assert o.status == "unavailable" and o.observation is None
        assert "/t/nobody_serves_this is not available" in o.detail
        # the argument-named service that nobody serves is just as unavailable
        o = ex.execute(ActionCall("named", ("apple",)), timeout=5)
        assert o.status == "unavailable" and "/t/named_apple" in o.detail
        # a mapping may declare that as a skill failure: then it is an observation
        o = ex.execute(ActionCall("missing_as_failure", ("apple",)), timeout=5)
        assert (o.status, o.observation) == ("ok", "failure")
        assert o.detail.startswith("unavailable:")


def test_handler_raises(dispatcher):
    d = dispatcher()
    with executor(d.info["url"]) as ex:
        o = ex.execute(ActionCall("raises", ("apple",)), timeout=5)
        assert o.status == "error" and o.observation is None
        assert "boom in the skill" in o.detail
        o = ex.execute(ActionCall("raises_as_failure", ("apple",)), timeout=5)
        assert (o.status, o.observation) == ("ok", "failure")
        # the dispatcher is still healthy afterwards
        assert ex.execute(ActionCall("ok", ("apple",)), timeout=5).observation == "success"


def test_handler_hangs_past_its_timeout(dispatcher, services):
    d = dispatcher()
    with executor(d.info["url"]) as ex:
        t0 = time.monotonic()
        o = ex.execute(ActionCall("hangs", ("apple",)), timeout=1.0)
        took = time.monotonic() - t0
        assert o.status == "timeout" and "did not answer within 1 s" in o.detail, o
        assert took < 4.0
        # the hung call does not block the next one
        assert ex.execute(ActionCall("ok", ("apple",)), timeout=5).observation == "success"


def test_unknown_observation_is_an_error_not_a_crash(dispatcher, services):
    d = dispatcher()
    with executor(d.info["url"]) as ex:
        services.echo_value = "maybe"
        o = ex.execute(ActionCall("echo", ("apple",)), timeout=5)  # dispatcher passes it through
        assert o.status == "error" and o.extra.get("unknown_observation")
        assert "unknown observation 'maybe'" in o.detail
        o = ex.execute(ActionCall("strict", ("apple",)), timeout=5)  # dispatcher refuses it
        assert (
            o.status == "error"
            and "result='maybe'" in o.detail
            and "not in the mapping" in o.detail
        )
        services.echo_value = "invalid"  # the skill saw its preconditions unmet: always allowed
        o = ex.execute(ActionCall("echo", ("apple",)), timeout=5)
        assert (o.status, o.observation) == ("ok", "invalid")
        services.echo_value = "success"


def test_unmapped_action_and_bad_argument_are_refused(dispatcher, services):
    d = dispatcher()
    before = dict(services.calls)
    with executor(d.info["url"]) as ex:
        o = ex.execute(ActionCall("rm_rf", ("apple",)), timeout=5)
        assert o.status == "error" and o.extra.get("refused")
        assert "not in the mapping" in o.detail
        o = ex.execute(ActionCall("ok", ("banana",)), timeout=5)
        assert o.status == "error" and "not an object of type 'thing'" in o.detail
        o = ex.execute(ActionCall("ok", ("../../x",)), timeout=5)
        assert o.status == "error" and "not a plain name" in o.detail
        o = ex.execute(ActionCall("ok", ("apple", "pear")), timeout=5)
        assert o.status == "error" and "takes 1 argument" in o.detail
        o = ex.execute(ActionCall("ok_", ("apple",)), timeout=5)
        assert "did you mean 'ok'" in o.detail
    assert services.calls == before  # no service was called


def test_non_loopback_listen_needs_a_token(ros_master):
    env = ros_master.env()
    env.pop("ROSPOMDP_TOKEN", None)
    cmd = [SYSTEM_PYTHON, "-m", "rospomdp.ros", "--mapping", str(FAULTS), "--host", "0.0.0.0",
           "--port", str(free_port())]  # fmt: skip
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert "refusing to listen on 0.0.0.0 without --token" in r.stderr


def test_token_is_checked(dispatcher):
    d = dispatcher(host="0.0.0.0", token="s3cret")
    port = int(d.info["port"])
    with executor(f"tcp://127.0.0.1:{port}", token="wrong") as ex:
        o = ex.execute(ActionCall("ok", ("apple",)), timeout=5)
        assert o.status == "stopped" and "auth" in o.detail
    with executor(f"tcp://127.0.0.1:{port}", token="s3cret") as ex:
        assert ex.execute(ActionCall("ok", ("apple",)), timeout=5).observation == "success"


def test_model_name_is_checked(dispatcher):
    d = dispatcher()
    with executor(d.info["url"], model_name="another_model") as ex:
        o = ex.execute(ActionCall("ok", ("apple",)), timeout=5)
        assert o.status == "stopped" and "serves model 'faults'" in o.detail


def _raw_session(port: int) -> tuple[socket.socket, object]:
    from rospomdp.protocol.wire import FrameReader

    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    s.sendall(b'{"v":1,"type":"hello","model":"faults","model_hash":""}\n')
    r = FrameReader(s)
    assert r.read(5)["type"] == "welcome"
    return s, r


def test_oversized_and_malformed_requests_reset_cleanly(dispatcher):
    d = dispatcher()
    port = int(d.info["port"])
    s, r = _raw_session(port)
    s.sendall(b'{"v":1,"type":"execute","id":"x","action":"ok","args":["' + b"a" * 70000 + b'"]}\n')
    msg = r.read(5)
    assert msg["type"] == "error" and msg["code"] == "too_large"
    s.close()
    s, r = _raw_session(port)
    s.sendall(b"this is not json\n")
    msg = r.read(5)
    assert msg["type"] == "error" and msg["code"] == "malformed"
    s.close()
    s, r = _raw_session(port)
    s.sendall(b'{"v":7,"type":"ping"}\n')
    assert r.read(5)["code"] == "version"
    s.close()
    # and the dispatcher still serves a proper client
    with executor(d.info["url"]) as ex:
        assert ex.execute(ActionCall("ok", ("apple",)), timeout=5).observation == "success"


def test_connection_drop_resends_the_same_id_and_is_not_executed_twice(dispatcher, services):
    d = dispatcher()
    ex = executor(d.info["url"])
    o = ex.execute(ActionCall("ok", ("apple",)), timeout=5, request_id="ep-drop-0")
    assert o.observation == "success" and not o.extra.get("replayed")
    n = services.calls["ok"]
    ex._sock.close()  # the connection drops under the executor's feet
    ex._sock = None
    ex._reader = None
    o = ex.execute(ActionCall("ok", ("apple",)), timeout=5, request_id="ep-drop-0")
    assert o.observation == "success" and o.extra["replayed"] is True
    assert services.calls["ok"] == n  # answered from the dispatcher's record
    # the same id for another action is refused
    o = ex.execute(ActionCall("ok", ("pear",)), timeout=5, request_id="ep-drop-0")
    assert o.status == "error" and "already used" in o.detail
    ex.close()


def test_connection_drop_mid_action_reattaches(dispatcher, services):
    d = dispatcher()
    ex = executor(d.info["url"])
    n = services.calls.get("slow", 0)
    # a first connection sends the request and vanishes while the skill runs
    s, r = _raw_session(int(d.info["port"]))
    s.sendall(b'{"v":1,"type":"execute","id":"ep-mid-0","action":"slow","args":["apple"]}\n')
    time.sleep(0.3)
    s.close()
    o = ex.execute(ActionCall("slow", ("apple",)), timeout=5, request_id="ep-mid-0")
    assert (o.status, o.observation) == ("ok", "success") and o.extra["replayed"] is True
    assert services.calls["slow"] == n + 1
    ex.close()


def test_dispatcher_down_then_back(ros_master, dispatcher, services, tmp_path):
    """The TCP connection drops because the dispatcher is gone; it comes back on the same port
    within the executor's retry budget and the action runs once."""
    port = free_port()
    d = dispatcher(port=port)
    ex = executor(d.info["url"], retries=8, backoff=0.2, max_backoff=1.0)
    assert ex.execute(ActionCall("ok", ("apple",)), timeout=5).observation == "success"
    d.stop()
    import threading

    restarted = {}
    t = threading.Thread(target=lambda: restarted.setdefault("d", dispatcher(port=port)))
    t.start()
    o = ex.execute(ActionCall("ok", ("apple",)), timeout=20)
    t.join(30)
    assert (o.status, o.observation) == ("ok", "success"), o
    assert o.extra["attempts"] > 1 and ex.reconnects >= 1
    ex.close()


def test_dispatcher_unreachable_is_a_clean_outcome():
    """Without ``max_outage`` the executor waits for as long as it takes; with it, the
    outcome is ``unavailable`` after that long."""
    ex = executor(f"tcp://127.0.0.1:{free_port()}", backoff=0.05, max_outage=1.0)
    o = ex.execute(ActionCall("ok", ("apple",)), timeout=2)
    assert o.status == "unavailable" and "unreachable for 1.0 s after" in o.detail
    assert o.extra["attempts"] >= 3


@pytest.mark.parametrize("policy", ["report", "retry"])
def test_dispatcher_killed_mid_action_and_restarted(dispatcher, services, tmp_path, policy):
    port = free_port()
    journal = tmp_path / "journal.jsonl"
    action = "slow" if policy == "report" else "slow_retry"
    d = dispatcher(port=port, journal=journal)
    n = services.calls.get("slow", 0)
    s, _ = _raw_session(port)
    req = {
        "v": 1,
        "type": "execute",
        "id": f"ep-kill-{policy}",
        "action": action,
        "args": ["apple"],
    }
    s.sendall((json.dumps(req) + "\n").encode())
    deadline = time.monotonic() + 5
    while services.calls.get("slow", 0) == n and time.monotonic() < deadline:
        time.sleep(0.02)
    d.kill()  # SIGKILL mid-action
    s.close()
    d2 = dispatcher(port=port, journal=journal)
    with executor(d2.info["url"]) as ex:
        o = ex.execute(ActionCall(action, ("apple",)), timeout=5, request_id=f"ep-kill-{policy}")
    # the call keeper outlived the dispatcher, got the robot's answer and recorded it: the
    # restarted dispatcher answers with it, whatever the on_interrupt policy
    assert (o.status, o.observation) == ("ok", "success"), o
    assert o.extra.get("recovered") is True and o.extra.get("replayed") is True
    assert services.calls["slow"] == n + 1  # never executed again
    lines = [json.loads(x) for x in journal.read_text().splitlines()]
    assert [x["event"] for x in lines if x["id"] == f"ep-kill-{policy}"][:1] == ["start"]


def test_dispatcher_runs_under_system_python_only(ros_master):
    """`python3 -m rospomdp.ros --help` under /usr/bin/python3 with only src on the path, and
    none of the planner's packages importable there."""
    env = ros_master.env()
    r = subprocess.run([SYSTEM_PYTHON, "-c", "import numpy"], env=env, capture_output=True)
    if r.returncode == 0:
        pytest.skip(
            "numpy is importable by the system Python here; the isolation claim is untestable"
        )
    r = subprocess.run([SYSTEM_PYTHON, "-m", "rospomdp.ros", "--help"], env=env,
                       capture_output=True, text=True, timeout=30)  # fmt: skip
    assert r.returncode == 0 and "--mapping" in r.stdout
    code = ("import sys, rospomdp.ros.__main__, rospomdp.ros.server, rospomdp.ros.caller, "
            "rospomdp.ros.mapping; bad=[m for m in sys.modules if m.split('.')[0] in "
            "('numpy','numba','rich','defusedxml','scipy')]; print(bad); sys.exit(1 if bad else 0)")  # fmt: skip
    r = subprocess.run([SYSTEM_PYTHON, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert str(SRC) in env["PYTHONPATH"]


def test_mapping_timeout_applies_when_the_planner_gives_none(dispatcher, services):
    d = dispatcher()
    with executor(d.info["url"]) as ex:
        t0 = time.monotonic()
        o = ex.execute(ActionCall("hangs", ("pear",)))  # mapping: timeout 1, wait 1
        assert o.status == "timeout" and "within 1 s" in o.detail
        assert time.monotonic() - t0 < 4.0
        assert ex.welcome["limits"]["hangs"] == [1.0, 1.0]


def test_request_ids_follow_the_episode_step(dispatcher, services):
    d = dispatcher()
    with executor(d.info["url"], episode="ep42") as ex:
        ex.set_step(7)
        o = ex.execute(ActionCall("ok", ("apple",)))
        assert o.extra["request_id"] == "ep42-t7-0" and not o.extra.get("replayed")
    n = services.calls["ok"]
    # a resumed planner (a new executor, same episode) re-asks step 7: the recorded result
    with executor(d.info["url"], episode="ep42") as ex:
        ex.set_step(7)
        o = ex.execute(ActionCall("ok", ("apple",)))
        assert o.observation == "success" and o.extra["replayed"] is True
    assert services.calls["ok"] == n


def test_unreachable_request_keeps_its_id_for_the_retry():
    ex = executor(f"tcp://127.0.0.1:{free_port()}", max_outage=0.2)
    a = ex.execute(ActionCall("ok", ("apple",)), timeout=1)
    b = ex.execute(ActionCall("ok", ("apple",)), timeout=1)
    c = ex.execute(ActionCall("ok", ("pear",)), timeout=1)
    assert a.status == b.status == "unavailable"
    assert a.extra["request_id"] == b.extra["request_id"] != c.extra["request_id"]


def test_journal_replays_finished_requests_after_a_restart(dispatcher, services, tmp_path):
    port = free_port()
    journal = tmp_path / "journal.jsonl"
    d = dispatcher(port=port, journal=journal)
    with executor(d.info["url"]) as ex:
        o = ex.execute(ActionCall("ok", ("pear",)), request_id="ep-j-0")
        assert o.observation == "failure"
    n = services.calls["ok"]
    d.kill()
    d2 = dispatcher(port=port, journal=journal)
    with executor(d2.info["url"]) as ex:
        o = ex.execute(ActionCall("ok", ("pear",)), request_id="ep-j-0")
    assert o.observation == "failure" and o.extra["replayed"] is True
    assert services.calls["ok"] == n  # the robot was not asked again
