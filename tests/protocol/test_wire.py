"""Frames of protocol v1: encoding, validation, the size cap, and a rogue dispatcher whose
responses are malformed or oversized (the planner must neither crash nor accept them)."""

from __future__ import annotations

import json
import socket
import threading

import pytest

from rospomdp.execution.dispatcher import DispatcherError, DispatcherExecutor, parse_url
from rospomdp.execution.executor import ActionCall
from rospomdp.protocol import wire
from rospomdp.protocol.wire import FrameReader, FrameTooLarge, ProtocolError, decode, encode


def test_encode_decode_round_trip():
    msg = {"type": "execute", "id": "ep-1", "action": "pick", "args": ["a", "b"], "timeout": 3.5}
    data = encode(msg)
    assert data.endswith(b"\n") and data.count(b"\n") == 1
    back = decode(data[:-1])
    assert back == {**msg, "v": wire.PROTOCOL_VERSION}


@pytest.mark.parametrize(
    "line, code, words",
    [
        (b"[1,2]", "malformed", "not an object"),
        (b"{oops", "malformed", "not JSON"),
        (b"\xff\xfe", "malformed", "not UTF-8"),
        (b'{"type":"ping"}', "version", "version None"),
        (b'{"v":2,"type":"ping"}', "version", "version 2"),
        (b'{"v":1,"type":"launch"}', "malformed", "unknown message type"),
        (b'{"v":1,"type":"execute","id":"x","action":"a"}', "malformed", "'args'"),
        (b'{"v":1,"type":"execute","id":"x y","action":"a","args":[]}', "malformed", "request id"),
        (b'{"v":1,"type":"execute","id":"x","action":"a","args":[1]}', "malformed", "strings"),
        (b'{"v":1,"type":"execute","id":"x","action":"a","args":[],"timeout":-1}', "malformed",
         "positive"),
        (b'{"v":1,"type":"execute","id":"x","action":"a","args":[],"timeout":NaN}', "malformed",
         "not JSON"),
        (b'{"v":1,"type":"result","id":"x","status":"great"}', "malformed", "status"),
        (b'{"v":1,"type":"result","id":"x","status":"ok","observation":3}', "malformed",
         "observation"),
        (b'{"v":1,"type":"result","id":"x","status":"ok","duration":-2}', "malformed", "duration"),
    ],
)  # fmt: skip
def test_bad_frames_are_named(line, code, words):
    with pytest.raises(ProtocolError) as e:
        decode(line)
    assert e.value.code == code and words in e.value.detail


def test_size_cap_on_send_and_receive():
    with pytest.raises(FrameTooLarge):
        encode({"type": "ping", "pad": "x" * wire.MAX_FRAME})
    a, b = socket.socketpair()
    try:
        r = FrameReader(b, limit=1000)
        a.sendall(b'{"v":1,"type":"ping"}\n' + b"x" * 2000)
        assert r.read(1)["type"] == "ping"  # the frame before the oversized one still arrives
        with pytest.raises(FrameTooLarge):
            r.read(1)
    finally:
        a.close()
        b.close()


def test_reader_deadline_returns_none():
    a, b = socket.socketpair()
    try:
        assert FrameReader(b).read(0.05) is None
        a.sendall(b'{"v":1,"type":"pong"}\n')
        assert FrameReader(b).read(1)["type"] == "pong"
    finally:
        a.close()
        b.close()


def test_parse_url():
    assert parse_url("tcp://127.0.0.1:2000").port == 2000
    assert parse_url("tcp://robot.local").port == wire.DEFAULT_PORT
    assert parse_url("legacy://localhost").mode == "legacy"
    assert parse_url("legacy://localhost").port == 1770
    for bad in ("http://x:1", "tcp://", "tcp://h:port"):
        with pytest.raises(DispatcherError):
            parse_url(bad)


class RogueDispatcher:
    """A TCP server that handshakes properly, then answers every execute with ``reply(msg)``."""

    def __init__(self, reply):
        self.reply = reply
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.connections = 0
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.connections += 1
            threading.Thread(target=self._conn, args=(c,), daemon=True).start()

    def _conn(self, c):
        with c:
            f = c.makefile("rb")
            try:
                f.readline()
                c.sendall(encode({"type": "welcome", "server": "rogue", "actions": {}}))
                while line := f.readline():
                    msg = json.loads(line)
                    if msg["type"] == "execute":
                        c.sendall(self.reply(msg))
            except OSError:
                pass

    def close(self):
        self.sock.close()


@pytest.mark.parametrize(
    "reply, words",
    [
        (lambda m: b"garbage\n", "not JSON"),
        (lambda m: b'{"v":1,"type":"result","id":"' + m["id"].encode() + b'","status":"yes"}\n',
         "status"),
        (lambda m: b'{"v":1,"type":"result","id":"' + m["id"].encode() + b'","status":"ok",'
         b'"observation":"' + b"s" * 70000 + b'"}\n', "exceeds"),
    ],
)  # fmt: skip
def test_malformed_or_oversized_response_is_retried_then_reported(reply, words):
    rogue = RogueDispatcher(reply)
    try:
        ex = DispatcherExecutor(f"tcp://127.0.0.1:{rogue.port}", retries=2, backoff=0.01)
        o = ex.execute(ActionCall("pick", ("can",)), timeout=2)
        assert o.status == "unavailable" and words in o.detail, o
        assert rogue.connections == 3  # each bad frame resets the connection, then a retry
        ex.close()
    finally:
        rogue.close()


def test_unknown_observation_from_the_wire():
    def reply(m):
        return encode(wire.result_msg(m["id"], "ok", "teleported", 0.1))

    rogue = RogueDispatcher(reply)
    try:
        ex = DispatcherExecutor(
            f"tcp://127.0.0.1:{rogue.port}", observations={"pick": ("failure", "success")}
        )
        o = ex.execute(ActionCall("pick", ("can",)), timeout=2)
        assert o.status == "error" and o.observation is None
        assert "unknown observation 'teleported'" in o.detail
        ex.close()
    finally:
        rogue.close()


def test_silent_dispatcher_times_out_via_heartbeats():
    """A dispatcher that accepts the request, then says nothing (not even pong)."""
    rogue = RogueDispatcher(lambda m: b"")
    try:
        ex = DispatcherExecutor(
            f"tcp://127.0.0.1:{rogue.port}", heartbeat=0.1, retries=1, backoff=0.01, slack=1.0
        )
        o = ex.execute(ActionCall("pick", ("can",)), timeout=1)
        assert o.status in ("unavailable", "timeout") and o.observation is None
        assert "heartbeats" in o.detail
        ex.close()
    finally:
        rogue.close()
