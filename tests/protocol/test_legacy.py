"""Legacy mode against a stand-in for the original ROS-POMDP dispatcher, written from NOTES.md
§5.3 and speaking ONLY that protocol: one connection per action, ``name,a1,a2\\0`` in (read with
one recv(1024), split on ',', non-printables stripped), ``name:result`` out, then close."""

from __future__ import annotations

import socket
import threading

import pytest

from rospomdp.execution.dispatcher import DispatcherExecutor
from rospomdp.execution.executor import ActionCall
from rospomdp.protocol import legacy
from rospomdp.protocol.wire import ProtocolError


class OriginalDispatcher:
    """The original tcp_server.py + dispatcher.py shape: ``<action>_action(*args)`` functions."""

    def __init__(self):
        self.received: list[bytes] = []
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(1)
        self.port = self.sock.getsockname()[1]
        threading.Thread(target=self.serve, daemon=True).start()

    # the skills, as in the original fake servers (ROS-Dispatcher: move_to_point, observe_can, pick)
    def robot_navigation_action(self, robot, location1, location2):
        return "1" if location2 != "elevator1" else "0"

    def sense_object_action(self, robot, obj, location):
        return "2" if location == "corridor" else "1"

    def pick_unknown_action(self, robot, obj, location):
        return "invalid action" if location != "corridor" else "true"

    def place_unknown_action(self, robot, obj1, obj2, location):
        return "false"

    def serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            data = conn.recv(1024)
            self.received.append(data)
            parts = data.decode().split(",")
            parts = ["".join(c for c in p if c.isprintable()) for p in parts]
            name, args = parts[0], parts[1:]
            result = getattr(self, name + "_action")(*args)
            conn.send(f"{name}:{result}".encode())
            conn.close()

    def close(self):
        self.sock.close()


@pytest.fixture
def original():
    d = OriginalDispatcher()
    yield d
    d.close()


ACHIEVE = ("failure", "success")
OBSERVE = ("failure", "observed_false", "observed_true")


def test_legacy_executor_against_the_original_protocol(original):
    obs = {"robot_navigation": ACHIEVE, "pick_unknown": ACHIEVE, "place_unknown": ACHIEVE,
           "sense_object": OBSERVE}  # fmt: skip
    ex = DispatcherExecutor(f"legacy://127.0.0.1:{original.port}", observations=obs)
    o = ex.execute(ActionCall("robot_navigation", ("armadillo", "near_elevator1", "corridor")), 5)
    assert (o.status, o.observation) == ("ok", "success")
    assert original.received[-1] == b"robot_navigation,armadillo,near_elevator1,corridor\0"
    o = ex.execute(ActionCall("sense_object", ("armadillo", "can", "corridor")), 5)
    assert o.observation == "observed_true" and o.extra["raw"] == "2"
    o = ex.execute(ActionCall("sense_object", ("armadillo", "can", "auditorium")), 5)
    assert o.observation == "observed_false"
    o = ex.execute(ActionCall("pick_unknown", ("armadillo", "can", "lab211")), 5)
    assert o.observation == "invalid"
    o = ex.execute(ActionCall("pick_unknown", ("armadillo", "can", "corridor")), 5)
    assert o.observation == "success"
    o = ex.execute(ActionCall("place_unknown", ("armadillo", "can", "table3", "auditorium")), 5)
    assert o.observation == "failure"
    o = ex.execute(ActionCall("robot_navigation", ("armadillo", "x", "elevator1")), 5)
    assert o.observation == "failure"
    assert len(original.received) == 7  # one connection per action


def test_legacy_server_gone_is_unavailable():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    ex = DispatcherExecutor(f"legacy://127.0.0.1:{port}", retries=1, backoff=0.01)
    o = ex.execute(ActionCall("pick_unknown", ("a", "b", "c")), 1)
    assert o.status == "unavailable" and o.extra["attempts"] == 2


def test_legacy_silent_server_times_out():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        ex = DispatcherExecutor(f"legacy://127.0.0.1:{s.getsockname()[1]}")
        o = ex.execute(ActionCall("pick_unknown", ("a", "b", "c")), 0.3)
        assert o.status == "timeout"
    finally:
        s.close()


def test_legacy_codec():
    assert legacy.encode_request("pick", ["r", "o"]) == b"pick,r,o\0"
    assert legacy.parse_request(b"pick,r,o\0") == ("pick", ["r", "o"])
    with pytest.raises(ProtocolError):
        legacy.encode_request("pick", ["a,b"])  # the format cannot quote a comma
    assert legacy.parse_response(b"pick:true", "pick") == "true"
    assert legacy.parse_response(b"a:1,pick:2", "pick") == "2"
    with pytest.raises(ProtocolError):
        legacy.parse_response(b"no colon", "pick")
    assert legacy.decode_value("success_false", None) == "observed_false"
    assert legacy.decode_value("-1", ACHIEVE) is None
    assert legacy.decode_value("1", ACHIEVE) == "success"
    assert legacy.decode_value("0", OBSERVE) == "failure"
