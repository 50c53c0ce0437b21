"""What another local process can do to a real dispatcher (a /usr/bin/python3 child on the real
rosmaster, rospy services in this process): hold sockets, flood it, skip the token, cancel
someone else's request, drip bytes, send frames built to crash it. None of it may stop the
planner, run the robot without the token, or kill a connection thread without an answer."""

from __future__ import annotations

import socket
import subprocess
import time

import pytest

from rospomdp.execution.executor import ActionCall
from rospomdp.protocol.wire import FrameReader
from rospomdp.ros.launch import SYSTEM_PYTHON, free_port

from .conftest import FAULTS
from .test_dispatcher_faults import _raw_session, executor

pytestmark = pytest.mark.ros


def _timed_ok(ex, arg: str = "apple") -> float:
    t0 = time.monotonic()
    o = ex.execute(ActionCall("ok", (arg,)), timeout=5)
    took = time.monotonic() - t0
    assert (o.status, o.observation) == ("ok", "success" if arg == "apple" else "failure"), o
    return took


def _idle_sockets(port: int, n: int) -> list[socket.socket]:
    return [socket.create_connection(("127.0.0.1", port), timeout=5) for _ in range(n)]


def test_idle_sockets_do_not_starve_the_planner(dispatcher):
    """8 sockets that never send hello (the dispatcher has a token), then 200 more: the
    planner's next action is not delayed by more than 1 s."""
    d = dispatcher(host="127.0.0.1", token="s3cret")
    port = int(d.info["port"])
    with executor(d.info["url"], token="s3cret") as ex:
        base = _timed_ok(ex)
        socks = _idle_sockets(port, 8)
        try:
            assert _timed_ok(ex) < base + 1.0
            socks += _idle_sockets(port, 200)
            assert _timed_ok(ex) < base + 1.0
        finally:
            for s in socks:
                s.close()
    # a new planner connection gets in as well while 200 idle sockets are open
    socks = _idle_sockets(port, 200)
    try:
        with executor(d.info["url"], token="s3cret") as ex2:
            assert _timed_ok(ex2, "pear") < base + 1.0
    finally:
        for s in socks:
            s.close()


def test_sessions_that_only_say_hello_do_not_starve_the_planner(dispatcher):
    """Without a token any local process may handshake: 200 concurrent sessions that say hello
    and then sit there take the slots of each other, never the working planner's."""
    d = dispatcher()
    port = int(d.info["port"])
    with executor(d.info["url"]) as ex:
        base = _timed_ok(ex)
        socks = []
        try:
            for _ in range(200):
                s = socket.create_connection(("127.0.0.1", port), timeout=5)
                s.sendall(b'{"v":1,"type":"hello","model":"faults","model_hash":""}\n')
                socks.append(s)
            assert _timed_ok(ex) < base + 1.0
            assert ex.reconnects == 0  # its own session was never the one dropped
            with executor(d.info["url"]) as ex2:  # nor is a planner that (re)connects now
                assert _timed_ok(ex2, "pear") < base + 1.0
        finally:
            for s in socks:
                s.close()


def test_unauthenticated_connections_are_dropped_after_the_hello_deadline(dispatcher):
    d = dispatcher(token="s3cret")
    s = socket.create_connection(("127.0.0.1", int(d.info["port"])), timeout=10)
    t0 = time.monotonic()
    msg = FrameReader(s).read(10)
    assert msg["type"] == "error" and msg["code"] == "handshake"
    assert time.monotonic() - t0 < 5  # HELLO_TIMEOUT is 2 s
    s.close()


def test_rate_limit_per_connection(dispatcher, services):
    d = dispatcher(extra_args=["--rate", "5"])
    before = services.calls.get("ok", 0)
    s, r = _raw_session(int(d.info["port"]))
    t0 = time.monotonic()
    for i in range(60):
        s.sendall(
            f'{{"v":1,"type":"execute","id":"flood-{i}","action":"ok","args":["apple"]}}\n'.encode()
        )
    replies = [r.read(10) for _ in range(60)]
    elapsed = time.monotonic() - t0
    s.close()
    refused = [m for m in replies if m.get("refused")]
    assert refused and all("per second" in m["detail"] for m in refused)
    # a refused request never reaches the robot; an accepted one does (on a loaded machine a
    # few of the 20 concurrent calls may answer ``timeout`` while still queued for the robot)
    accepted = [m for m in replies if not m.get("refused")]
    assert all(m["status"] in ("ok", "timeout") for m in accepted), accepted
    deadline = time.monotonic() + 5
    while services.calls.get("ok", 0) - before < len(accepted) and time.monotonic() < deadline:
        time.sleep(0.05)
    ran = services.calls.get("ok", 0) - before
    assert sum(m["status"] == "ok" for m in accepted) <= ran <= len(accepted) == 60 - len(refused)
    assert ran <= 20 + 5 * elapsed + 1  # the burst, then 5 per second
    # the planner's executor is slowed to the limit, not stopped: it resends what was refused
    n = services.calls.get("ok", 0)
    with executor(d.info["url"]) as ex:
        outs = [ex.execute(ActionCall("ok", ("apple",)), timeout=5) for _ in range(30)]
    assert all((o.status, o.observation) == ("ok", "success") for o in outs)
    assert services.calls["ok"] == n + 30


def test_only_the_sending_connection_may_cancel(dispatcher, services):
    d = dispatcher()
    port = int(d.info["port"])
    n = services.calls.get("slow", 0)
    a, ra = _raw_session(port)
    b, rb = _raw_session(port)
    a.sendall(b'{"v":1,"type":"execute","id":"mine-1","action":"slow","args":["apple"]}\n')
    time.sleep(0.3)
    b.sendall(b'{"v":1,"type":"cancel","id":"mine-1"}\n')
    other = rb.read(5)
    assert other["type"] == "result" and other["refused"] is True
    assert "another connection" in other["detail"]
    mine = ra.read(10)
    assert (mine["status"], mine["observation"]) == ("ok", "success")
    assert services.calls["slow"] == n + 1
    a.close()
    b.close()


@pytest.mark.parametrize(
    "frame",
    [
        b"[" * 60000 + b"\n",
        b'{"v":1,"type":"execute","id":"big-1","action":"ok","args":["apple"],"timeout":1'
        + b"0" * 400
        + b"}\n",
        b'{"v":1,"type":"execute","id":"big-2","action":"ok","args":["apple"],"timeout":1e300}\n',
        b'{"v":1,"type":"execute","id":"big-3","action":"ok","args":["apple"],"timeout":1e999}\n',
        b'{"v":1,"type":"execute","id":"big-4","action":"ok","args":{"a":1}}\n',
    ],
)
def test_frames_built_to_crash_get_an_error_frame(dispatcher, services, frame):
    """Each was a dead connection thread (or a robot call answered 'error'): now an error frame,
    no service call, and the dispatcher serves on."""
    d = dispatcher()
    before = dict(services.calls)
    s, r = _raw_session(int(d.info["port"]))
    s.sendall(frame)
    msg = r.read(5)
    assert msg is not None and msg["type"] == "error" and msg["code"] == "malformed", msg
    s.close()
    assert services.calls == before
    with executor(d.info["url"]) as ex:
        _timed_ok(ex)


def test_legacy_port_with_a_token_refuses_to_start(ros_master):
    env = ros_master.env()
    env["ROSPOMDP_TOKEN"] = "s3cret"
    cmd = [SYSTEM_PYTHON, "-m", "rospomdp.ros", "--mapping", str(FAULTS), "--port",
           str(free_port()), "--legacy-port", str(free_port())]  # fmt: skip
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert "--legacy-port cannot be used with a token" in r.stderr


@pytest.mark.slow  # waits out the 10 s deadline
def test_legacy_read_has_an_overall_deadline(dispatcher, services):
    """One byte every 2 s used to keep a legacy connection open indefinitely; the whole request
    now has READ_TIMEOUT (10 s), and nothing is called."""
    lport = free_port()
    dispatcher(extra_args=["--legacy-port", str(lport)])
    before = dict(services.calls)
    s = socket.create_connection(("127.0.0.1", lport), timeout=30)
    t0 = time.monotonic()
    closed = None
    for ch in b"ok,apple,xxxxxxxxxxx":
        try:
            s.sendall(bytes([ch]))
            s.settimeout(2.0)
            if s.recv(100) is not None:
                closed = time.monotonic() - t0
                break
        except TimeoutError:
            continue
        except OSError:
            closed = time.monotonic() - t0
            break
    s.close()
    assert closed is not None and closed < 14, closed
    assert services.calls == before


def test_request_log_goes_to_stderr(dispatcher):
    """docs/skill-mapping.md: the dispatcher logs each request on stderr (rospy's init_node
    used to move it into $ROS_HOME/log)."""
    d = dispatcher(port=free_port())
    with executor(d.info["url"]) as ex:
        o = ex.execute(ActionCall("ok", ("apple",)), timeout=5)
    rid = o.extra["request_id"]
    deadline = time.monotonic() + 5
    while f"executing {rid}" not in d.output() and time.monotonic() < deadline:
        time.sleep(0.05)
    out = d.output()  # the child's stderr
    assert f"executing {rid}" in out and f"{rid} -> ok success" in out
