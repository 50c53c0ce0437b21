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


class SilentServer:
    """Accepts, reads the request and never answers (``close_after``: closes without a word)."""

    def __init__(self, close_after: bool = False):
        self.requests: list[bytes] = []
        self.close_after = close_after
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.conns: list[socket.socket] = []
        threading.Thread(target=self.serve, daemon=True).start()

    def serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.requests.append(conn.recv(1024))
            if self.close_after:
                conn.close()
            else:
                self.conns.append(conn)

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


@pytest.mark.parametrize("close_after", [False, True])
def test_legacy_lost_answer_is_never_resent_by_the_loop(close_after, tmp_path):
    """A legacy server that never answers (or closes without answering): the episode loop sends
    the action once, stops, and says what the operator must check; nothing is resent."""
    from rospomdp.execution.log import read_log
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.solvers.base import SolverConfig

    compiled = compile_path("examples/armadillo")
    srv = SilentServer(close_after)
    try:
        ex = DispatcherExecutor.for_model(
            f"legacy://127.0.0.1:{srv.port}", compiled.model, default_timeout=0.5
        )
        log = tmp_path / "e.jsonl"
        r = run_one(compiled, "pomcp", SolverConfig(sims_per_move=50, time_per_move=None),
                    EpisodeConfig(seed=1, max_steps=3, retries=2), executor=ex,
                    log_path=log)  # fmt: skip
    finally:
        srv.close()
    assert len(srv.requests) == 1, srv.requests
    assert r.steps == 0 and "not resent" in r.reason and "Check on the robot" in r.reason
    recs = read_log(log)
    assert [x["event"] for x in recs if x["type"] == "event"] == ["sent"]
    assert recs[-1]["type"] == "end" and not [x for x in recs if x.get("event") == "retry"]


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


def test_resume_after_a_lost_legacy_answer_needs_the_operator(tmp_path, capsys):
    """A lost legacy answer stops the run; ``run --resume`` then refuses to send the action
    again and says how to go on; ``--outcome`` (after checking the robot) settles it in the
    log and the episode continues, the lost action never sent twice."""
    from rospomdp.cli import main
    from rospomdp.execution.log import read_log

    silent = SilentServer(close_after=True)
    log = tmp_path / "e.jsonl"
    common = ["examples/armadillo", "--sims", "50", "--seed", "1", "--max-steps", "3"]
    try:
        code = main(["run", *common, "--executor", f"legacy://127.0.0.1:{silent.port}",
                     "--log", str(log)])  # fmt: skip
        assert code == 3 and len(silent.requests) == 1
        err = capsys.readouterr()
        assert "internal error" not in err.err
        code = main(["run", *common, "--executor", f"legacy://127.0.0.1:{silent.port}",
                     "--resume", str(log)])  # fmt: skip
        err = capsys.readouterr().err
        assert code == 2 and "cannot ask for it again" in err and "--outcome" in err
        assert len(silent.requests) == 1  # not resent
    finally:
        silent.close()
    sent = next(r for r in read_log(log) if r.get("event") == "sent")
    original = OriginalDispatcher()
    try:
        code = main(["run", *common, "--executor", f"legacy://127.0.0.1:{original.port}",
                     "--resume", str(log), "--outcome", "none"])  # fmt: skip
        assert code in (0, 3), capsys.readouterr().err
    finally:
        original.close()
    recs = read_log(log)
    op = [r for r in recs if r.get("event") == "operator_outcome"]
    assert op == [{"type": "event", "t": 0, "event": "operator_outcome",
                   "action": sent["action"], "observation": None}]  # fmt: skip
    ok = [r for r in recs if r["type"] == "step" and r["status"] == "ok"]
    assert len(ok) == 3 and len(original.received) == 3
    assert recs[-1]["type"] == "end"


def test_operator_outcome_becomes_the_step(tmp_path, capsys):
    from rospomdp.cli import main
    from rospomdp.execution.dispatcher import model_observations
    from rospomdp.execution.log import read_log
    from rospomdp.io.loader import load_model

    silent = SilentServer(close_after=True)
    log = tmp_path / "e.jsonl"
    common = ["examples/armadillo", "--sims", "50", "--seed", "1", "--max-steps", "2"]
    try:
        main(["run", *common, "--executor", f"legacy://127.0.0.1:{silent.port}",
              "--log", str(log)])  # fmt: skip
    finally:
        silent.close()
    sent = next(r for r in read_log(log) if r.get("event") == "sent")
    symbol = model_observations(load_model("examples/armadillo"))[sent["action"].split("(")[0]][-1]
    code = main(["run", *common, "--executor", "legacy://127.0.0.1:1", "--resume", str(log),
                 "--outcome", "teleported"])  # fmt: skip
    assert code == 2 and "--outcome 'teleported'" in capsys.readouterr().err
    assert not [r for r in read_log(log) if r.get("event") == "operator_outcome"]
    original = OriginalDispatcher()
    try:
        code = main(["run", *common, "--executor", f"legacy://127.0.0.1:{original.port}",
                     "--resume", str(log), "--outcome", symbol])  # fmt: skip
    finally:
        original.close()
    ok = [r for r in read_log(log) if r["type"] == "step" and r["status"] == "ok"]
    assert ok[0]["action"] == sent["action"] and ok[0]["observation"] == symbol
    assert "reported by the operator" in ok[0]["detail"]
    assert len(ok) == 2 and len(original.received) == 1
