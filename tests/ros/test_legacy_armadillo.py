"""The legacy listener on the real ARMadillo stack answers in the original Solver's words: the
simulated robot's services return their raw values (``seen``, ``not_seen``, ``failed`` ...), the
listener sends ``success_true``/``success_false``/``true``/``false``/``invalid``, each the word
for the observation the robot node's own trace records."""

from __future__ import annotations

import socket

import pytest

from rospomdp.ros.launch import free_port, start_dispatcher, start_robot
from rospomdp.ros.legacy_server import original_word

from .test_planner_faults import _trace
from .test_planner_ros import ARMADILLO, MAPPING

pytestmark = pytest.mark.ros

ORIGINAL_WORDS = {"true", "false", "success_true", "success_false", "invalid"}
REQUESTS = [  # the exact bytes the original Java client sends (NOTES.md §5.3)
    b"sense_object,armadillo,can,corridor\0",
    b"robot_navigation,armadillo,near_elevator1,corridor\0",
    b"sense_object,armadillo,can,corridor\0",
    b"sense_object,armadillo,can,auditorium\0",
    b"pick_unknown,armadillo,can,corridor\0",
    b"robot_navigation,armadillo,corridor,auditorium\0",
]


def _ask(port: int, request: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(request)
        answer = b""
        while chunk := s.recv(100):
            answer += chunk
    return answer


def test_legacy_answers_are_the_original_words(ros_master, tmp_path):
    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=5, logdir=tmp_path,
                        extra_args=["--trace", str(trace)])  # fmt: skip
    lport = free_port()
    disp = start_dispatcher(ros_master, MAPPING, logdir=tmp_path,
                            extra_args=["--legacy-port", str(lport)])  # fmt: skip
    try:
        answers = [_ask(lport, r).decode() for r in REQUESTS]
    finally:
        disp.stop()
        robot.stop()
    steps = _trace(trace)
    assert len(steps) == len(REQUESTS)
    for request, answer, step in zip(REQUESTS, answers, steps, strict=True):
        name, word = answer.split(":", 1)
        assert name == request.split(b",")[0].decode()
        assert word in ORIGINAL_WORDS, answer
        assert word == original_word(step["observation"]), (answer, step)
    assert {a.split(":", 1)[1] for a in answers} - {"invalid"}, answers  # sensing words too
