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
         "seconds in (0, 86400]"),
        # the probes: each was a dead thread, an internal error or a robot call
        (b"[" * 60000, "malformed", "nested deeper than 16"),
        (b'{"v":1,"type":"ping","t":' + b"[" * 17 + b"]" * 17 + b"}", "malformed", "nested"),
        (b'{"v":1,"type":"execute","id":"x","action":"a","args":[],"timeout":1e300}',
         "malformed", "seconds in (0, 86400]"),
        (b'{"v":1,"type":"execute","id":"x","action":"a","args":[],"timeout":1' + b"0" * 400
         + b"}", "malformed", "digits"),
        (b'{"v":1,"type":"execute","id":"x","action":"a","args":[],"timeout":1e400}',
         "malformed", "not a finite"),
        (b'{"v":1,"type":"result","id":"x","status":"ok"}', "malformed", "'duration'"),
        (b'{"v":1,"type":"result","id":"x","status":"ok","duration":"1"}', "malformed",
         "'duration'"),
        (b'{"v":1,"type":"result","id":"x","status":"ok","duration":1,"replayed":"yes"}',
         "malformed", "replayed"),
        (b'{"v":1,"type":"welcome","server":"s","actions":{},"limits":{"a":"x"}}', "malformed",
         "limits"),
        (b'{"v":1,"type":"welcome","server":"s","actions":{},"limits":{"a":[1,"2"]}}',
         "malformed", "limits"),
        (b'{"v":1,"type":"welcome","server":"s","actions":{},"limits":[]}', "malformed",
         "'limits'"),
        (b'{"v":1,"type":"welcome","server":"s","actions":{"a":[1]},"limits":{}}', "malformed",
         "actions"),
        (b'{"v":1,"type":"hello","model":"m","model_hash":"h","objects":{"t":[1]}}', "malformed",
         "objects"),
        (b'{"v":1,"type":"cancel","id":"../x"}', "malformed", "request id"),
        (b'{"v":1,"type":"execute","id":"x","action":"a","args":[],"timeout":NaN}', "malformed",
         "not JSON"),
        (b'{"v":1,"type":"result","id":"x","status":"great","duration":0}', "malformed", "status"),
        (b'{"v":1,"type":"result","id":"x","status":"ok","observation":3,"duration":0}', "malformed",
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

    def __init__(self, reply, welcome=None, pong=False):
        self.reply = reply
        self.pong = pong
        self.executes = 0
        self.welcome = welcome or encode(
            {"type": "welcome", "server": "rogue", "actions": {}, "limits": {}}
        )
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
                c.sendall(self.welcome)
                while line := f.readline():
                    msg = json.loads(line)
                    if msg["type"] == "execute":
                        self.executes += 1
                        c.sendall(self.reply(msg))
                    elif msg["type"] == "ping" and self.pong:
                        c.sendall(encode({"type": "pong"}))
            except OSError:
                pass

    def close(self):
        self.sock.close()


@pytest.mark.parametrize(
    "reply, words",
    [
        (lambda m: b"garbage\n", "not JSON"),
        (lambda m: b'{"v":1,"type":"result","id":"' + m["id"].encode() + b'","status":"yes","duration":0}\n',
         "status"),
        (lambda m: b'{"v":1,"type":"result","id":"' + m["id"].encode() + b'","status":"ok"}\n',
         "'duration'"),
        (lambda m: b"[" * 60000 + b"\n", "nested"),
        (lambda m: b'{"v":1,"type":"result","id":"' + m["id"].encode() + b'","status":"ok",'
         b'"observation":"' + b"s" * 70000 + b'"}\n', "exceeds"),
    ],
)  # fmt: skip
def test_malformed_or_oversized_response_is_retried_then_reported(reply, words):
    rogue = RogueDispatcher(reply)
    try:
        ex = DispatcherExecutor(f"tcp://127.0.0.1:{rogue.port}", retries=2, backoff=0.01)
        o = ex.execute(ActionCall("pick", ("can",)), timeout=2)
        assert o.status == "error" and words in o.detail and "broke the protocol" in o.detail, o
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
        assert o.status in ("error", "timeout") and o.observation is None
        assert "heartbeats" in o.detail
        ex.close()
    finally:
        rogue.close()


def _result(m, **fields):
    return encode({"type": "result", "id": m["id"], "status": "ok", **fields})


@pytest.mark.parametrize(
    "reply, welcome, words",
    [
        (lambda m: b'{"v":1,"type":"result","id":"' + m["id"].encode()
         + b'","status":"ok","observation":"success"}\n', None, "'duration'"),
        (lambda m: _result(m, observation="success", duration=0.1),
         encode({"type": "welcome", "server": "r", "actions": {}, "limits": {"x": ["a", 1]}}),
         "limits"),
        (lambda m: _result(m, observation="success", duration=0.1),
         encode({"type": "welcome", "server": "r", "actions": {}, "limits": ["a"]}), "'limits'"),
        (lambda m: b"{" * 60000 + b"\n", None, "nested"),
        (lambda m: b'{"v":1,"type":"result","id":"' + m["id"].encode()
         + b'","status":"ok","duration":1' + b"0" * 400 + b"}\n", None, "digits"),
    ],
)  # fmt: skip
def test_buggy_dispatcher_ends_the_step_cleanly_with_the_log_complete(reply, welcome, words,
                                                                     tmp_path):  # fmt: skip
    """A v1 dispatcher that answers nonsense: the planner's loop ends the step with status
    ``error`` and the reason, the log has the step and an end record, no internal error."""
    from rospomdp.execution.log import read_log
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.solvers.base import SolverConfig

    compiled = compile_path("examples/armadillo")
    rogue = RogueDispatcher(reply, welcome)
    log = tmp_path / "e.jsonl"
    try:
        ex = DispatcherExecutor.for_model(f"tcp://127.0.0.1:{rogue.port}", compiled.model,
                                          retries=1, backoff=0.01)  # fmt: skip
        r = run_one(compiled, "pomcp", SolverConfig(sims_per_move=50, time_per_move=None),
                    EpisodeConfig(seed=1, max_steps=3), executor=ex, log_path=log)  # fmt: skip
        ex.close()
    finally:
        rogue.close()
    assert r.steps == 0 and r.reason.startswith("executor: error") and words in r.reason, r
    recs = read_log(log)
    steps = [x for x in recs if x["type"] == "step"]
    assert len(steps) == 1 and steps[0]["status"] == "error" and steps[0]["observation"] is None
    assert recs[-1]["type"] == "end" and recs[-1]["reason"] == r.reason


@pytest.mark.parametrize("url", ["ftp://x", "tcp://h:notaport", "tcp://h:99999", "legacy://"])
def test_bad_executor_url_is_a_clean_error(url, capsys):
    from rospomdp.cli import main

    code = main(["run", "examples/armadillo", "--sims", "10", "--executor", url])
    err = capsys.readouterr().err
    assert code == 2 and "error: executor URL" in err and "internal error" not in err


def test_connected_dispatcher_that_never_answers_is_not_retried(tmp_path):
    """Pongs but no result past the deadline: the robot may still be acting, so the step ends
    with ``error`` (unknown fate) and the loop does not send the action again."""
    from rospomdp.execution.log import read_log
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.solvers.base import SolverConfig

    compiled = compile_path("examples/armadillo")
    rogue = RogueDispatcher(lambda m: b"", pong=True)
    log = tmp_path / "e.jsonl"
    try:
        ex = DispatcherExecutor.for_model(f"tcp://127.0.0.1:{rogue.port}", compiled.model,
                                          heartbeat=0.1, slack=0.5, default_timeout=0.5)  # fmt: skip
        r = run_one(compiled, "pomcp", SolverConfig(sims_per_move=50, time_per_move=None),
                    EpisodeConfig(seed=1, max_steps=3, retries=2), executor=ex,
                    log_path=log)  # fmt: skip
        ex.close()
    finally:
        rogue.close()
    assert rogue.executes == 1
    assert r.steps == 0 and "may have run" in r.reason
    assert not [x for x in read_log(log) if x.get("event") == "retry"]
