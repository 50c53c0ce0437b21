"""Either side dies or goes away, on the real ARMadillo stack: the planner killed after it sent
an action (``run --resume`` with other planner settings picks up the robot's real outcome), the
dispatcher away longer than any retry budget (the planner waits and says so), and
``rospomdp demo --ros`` stopped by a signal (no process and no temporary folder left)."""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rospomdp.ros.launch import free_port, start_dispatcher, start_robot

from .test_planner_faults import _ok_steps_match, _records, _trace, fast_mapping
from .test_planner_ros import ARMADILLO, _executor, _run

pytestmark = pytest.mark.ros
CLI = [str(Path(sys.executable).parent / "rospomdp")]


@pytest.fixture(scope="module")
def compiled():
    from rospomdp.execution.session import compile_path

    return compile_path(ARMADILLO)


def _wait_for(pred, timeout: float = 60.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not reached within {timeout:g} s")
        time.sleep(0.05)


def _events(log: Path) -> list[dict]:
    if not log.exists():
        return []
    out = []
    for line in log.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            pass
    return out


@pytest.mark.slow  # two CLI runs and a slow robot: 15 s
def test_planner_killed_after_sending_resumes_with_other_settings(ros_master, tmp_path):
    """SIGKILL ``rospomdp run`` while the robot performs step 1 (the log says *sent*, not yet
    the step); ``run --resume`` with other ``--sims`` asks for that request instead of planning
    anew: the robot ran every action once and the log has each with its real outcome."""
    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=7, logdir=tmp_path,
                        extra_args=["--trace", str(trace), "--delay", "1.5"])  # fmt: skip
    disp = start_dispatcher(ros_master, fast_mapping(tmp_path, timeout=5.0), logdir=tmp_path)
    log = tmp_path / "episode.jsonl"
    common = [str(ARMADILLO), "--executor", disp.info["url"], "--max-steps", "3"]
    try:
        first = subprocess.Popen([*CLI, "run", *common, "--log", str(log), "--seed", "7",
                                  "--sims", "300"], stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
        _wait_for(lambda: any(r.get("event") == "sent" and r["t"] == 1 for r in _events(log)),
                  what="step 1 sent")  # fmt: skip
        os.killpg(first.pid, signal.SIGKILL)
        first.wait(10)
        sent = next(r for r in _events(log) if r.get("event") == "sent" and r["t"] == 1)
        assert not [r for r in _events(log) if r["type"] == "step" and r["t"] == 1]
        r = subprocess.run([*CLI, "run", *common, "--resume", str(log), "--sims", "40"],
                           capture_output=True, text=True, timeout=120)  # fmt: skip
        assert r.returncode in (0, 3), r.stderr
        assert "internal error" not in r.stderr
    finally:
        disp.stop()
        robot.stop()
    records = _records(log)
    robot_steps = _trace(trace)
    steps = _ok_steps_match(records, robot_steps)  # once each, with the robot's outcome
    assert len(steps) == 3 and len(robot_steps) == 3
    assert steps[1]["action"] == sent["action"]
    resumed = next(x for x in records if x.get("event") == "resumed")
    assert resumed["pending"] == sent["action"] and resumed["request_id"] == sent["request_id"]
    assert records[-1]["type"] == "end"


@pytest.mark.slow  # a 5 s outage and three dispatcher starts: 16 s
def test_dispatcher_away_longer_than_any_retry_budget(ros_master, tmp_path, compiled, caplog):
    """The dispatcher is stopped after step 0 and back 5 s later (longer than this executor's
    retries would last): the planner waits, says so, and the episode goes on."""
    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=3, logdir=tmp_path,
                        extra_args=["--trace", str(trace)])  # fmt: skip
    mapping = fast_mapping(tmp_path)
    port = free_port()
    journal = tmp_path / "journal.jsonl"
    procs = [start_dispatcher(ros_master, mapping, port=port, journal=journal, logdir=tmp_path)]

    def outage():
        procs[0].stop()
        time.sleep(5.0)
        procs.append(start_dispatcher(ros_master, mapping, port=port, journal=journal,
                                      logdir=tmp_path))  # fmt: skip

    def on_step(rec):
        if rec.t == 0:
            threading.Thread(target=outage, daemon=True).start()
            time.sleep(0.5)  # let the stop happen before the next request

    caplog.set_level(logging.WARNING, "rospomdp.execution.dispatcher")
    try:
        with _executor(compiled, procs[0].info["url"], retries=1, backoff=0.1,
                       max_backoff=1.0) as ex:  # fmt: skip
            r = _run(compiled, ex, tmp_path / "episode.jsonl", seed=3, sims=300, max_steps=3,
                     on_step=on_step)  # fmt: skip
    finally:
        for p in procs:
            p.stop()
        robot.stop()
    assert r.steps == 3, r.reason
    _ok_steps_match(_records(tmp_path / "episode.jsonl"), _trace(trace))
    waits = [m for m in caplog.messages if "unreachable for" in m and "waiting for it" in m]
    assert len(waits) >= 3 and any("is back after" in m for m in caplog.messages)


def _processes_with_env(marker: str) -> list[int]:
    """Pids of live processes whose environment contains ``marker``."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                env = f.read()
            with open(f"/proc/{d}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    continue
        except OSError:
            continue
        if marker.encode() in env:
            out.append(int(d))
    return out


def _default_sigint() -> None:
    """In the child before exec: Ctrl-C's default. A shell starts a background job (a CI
    runner's, ``cmd &``) with SIGINT ignored, the child would inherit that, and a Python
    started with SIGINT ignored keeps ignoring it, as a Unix program should."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow  # a whole demo stack per signal: 10-15 s each
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_demo_stopped_by_a_signal_leaves_nothing_behind(tmp_path, sig):
    """``rospomdp demo --ros`` run from another directory (its default model is found from the
    package), stopped mid-episode: rosmaster, the robot node, the dispatcher and its call
    keeper all end; after SIGTERM/SIGINT no ``rospomdp_*`` temporary folder is left."""
    if shutil.which("rosmaster") is None:
        pytest.skip("rosmaster not installed")
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    marker = f"TMPDIR={tmpdir}"
    env = dict(os.environ, TMPDIR=str(tmpdir))
    for k in ("ROS_MASTER_URI", "ROS_HOME"):
        env.pop(k, None)
    # POMCP spends all of its 2 s on each decision, so the signal sent 1 s after the dispatcher
    # is up lands mid-episode (DESPOT stops once its bounds meet and can finish within 1 s)
    demo = subprocess.Popen([*CLI, "demo", "--ros", "--max-steps", "40", "--solver", "pomcp",
                             "--time", "2"],
                            cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)  # fmt: skip
    try:
        assert demo.stderr is not None
        for line in demo.stderr:
            if "dispatcher at" in line:
                break
        else:
            pytest.fail(f"demo did not start (exit code {demo.wait()})")
        threading.Thread(target=demo.stderr.read, daemon=True).start()  # keep the pipe drained
        assert len(_processes_with_env(marker)) >= 4  # master, robot, dispatcher, keeper
        time.sleep(1.0)
        demo.send_signal(sig)
        demo.wait(60)
        _wait_for(lambda: not _processes_with_env(marker), 30, "every child gone")
        if sig != signal.SIGKILL:
            left = [p.name for p in tmpdir.iterdir() if p.name.startswith("rospomdp_")]
            assert left == []
            assert demo.returncode != 0  # stopped, not finished
    finally:
        if demo.poll() is None:
            demo.kill()
        for pid in _processes_with_env(marker):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_terminate_on_signals_restores_every_handler_it_touched():
    """The SIGTERM handler ignores SIGTERM, SIGHUP and SIGINT while the cleanup runs; leaving
    the ``with`` block restores all three (a library caller keeps its Ctrl-C)."""
    from rospomdp.ros.launch import terminate_on_signals

    sigs = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
    before = {s: signal.getsignal(s) for s in sigs}
    with pytest.raises(SystemExit) as stopped:
        with terminate_on_signals():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises in the main thread before this ends
    assert stopped.value.code == 128 + signal.SIGTERM
    assert {s: signal.getsignal(s) for s in sigs} == before
