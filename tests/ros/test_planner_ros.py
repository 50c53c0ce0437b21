"""The planner's own loop (``run_one``) acting through real ROS: DispatcherExecutor -> TCP ->
dispatcher (/usr/bin/python3) -> rospy -> the simulated ARMadillo robot."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from rospomdp.execution.dispatcher import DispatcherExecutor
from rospomdp.ros.launch import free_port, start_dispatcher, start_robot

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
ARMADILLO = ROOT / "examples" / "armadillo"
MAPPING = ARMADILLO / "ros" / "mapping.yaml"


@pytest.fixture(scope="module")
def compiled():
    from rospomdp.execution.session import compile_path

    return compile_path(ARMADILLO)


def _executor(compiled, url, **kw):
    return DispatcherExecutor.for_model(url, compiled.model, **kw)


def _run(compiled, ex, log, seed, sims, max_steps, on_step=None, **solver):
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import run_one
    from rospomdp.solvers.base import SolverConfig

    scfg = SolverConfig.from_settings(
        {"sims_per_move": sims, "time_per_move": None, "seed": seed, **solver}
    )
    cfg = EpisodeConfig(seed=seed, max_steps=max_steps)
    return run_one(compiled, "pomcp", scfg, cfg, executor=ex, log_path=log, on_step=on_step)


def _same_steps(log: Path, trace: Path) -> tuple[list[dict], list[dict]]:
    """Nothing lost or doubled: the planner's logged steps are exactly the robot's steps."""
    steps = [r for r in map(json.loads, log.read_text().splitlines()) if r["type"] == "step"]
    robot = [json.loads(x) for x in trace.read_text().splitlines()] if trace.exists() else []
    assert [(s["action"], s["observation"]) for s in steps] == [
        (r["action"], r["observation"]) for r in robot
    ]
    assert all(s["status"] == "ok" for s in steps)
    return steps, robot


def test_planner_loop_through_ros(ros_master, tmp_path, compiled):
    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=3, logdir=tmp_path,
                        extra_args=["--trace", str(trace)])  # fmt: skip
    disp = start_dispatcher(ros_master, MAPPING, logdir=tmp_path)
    try:
        with _executor(compiled, disp.info["url"]) as ex:
            r = _run(compiled, ex, tmp_path / "episode.jsonl", seed=3, sims=500, max_steps=5)
        assert r.steps == 5 and r.reason == "step limit"
        _same_steps(tmp_path / "episode.jsonl", trace)
    finally:
        disp.stop()
        robot.stop()


def test_dispatcher_killed_mid_episode_and_restarted(ros_master, tmp_path, compiled):
    """SIGKILL the dispatcher after step 1; it is restarted 0.5 s later on the same port with
    the same journal. The executor reconnects, the episode goes on, no step is lost."""
    trace = tmp_path / "trace.jsonl"
    port = free_port()
    journal = tmp_path / "journal.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=1, seed=4, logdir=tmp_path,
                        extra_args=["--trace", str(trace)])  # fmt: skip
    procs = [start_dispatcher(ros_master, MAPPING, port=port, journal=journal, logdir=tmp_path)]

    def restart():
        procs.append(start_dispatcher(ros_master, MAPPING, port=port, journal=journal,
                                      logdir=tmp_path))  # fmt: skip

    def on_step(rec):
        if rec.t == 1:
            procs[0].kill()
            threading.Timer(0.5, restart).start()

    try:
        with _executor(compiled, procs[0].info["url"], retries=8, backoff=0.2) as ex:
            r = _run(compiled, ex, tmp_path / "episode.jsonl", seed=4, sims=300, max_steps=4,
                     on_step=on_step)  # fmt: skip
            assert ex.reconnects >= 1
        assert r.steps == 4, r.reason
        _same_steps(tmp_path / "episode.jsonl", trace)
    finally:
        for p in procs:
            p.stop()
        robot.stop()


@pytest.mark.parametrize("world", [1, 2])
def test_planner_reaches_the_goal_through_ros(ros_master, tmp_path, compiled, world):
    """The paper's task end to end: POMCP plans, every action goes TCP -> dispatcher -> rospy
    -> the robot node, and the robot's true world (world 1: can in the corridor, world 2:
    outside lab 211) reaches the goal. candidates="state" because, measured at 06:30 UTC, the
    default "union" does not reach the goal within 20 steps at 20000 simulations per move."""
    trace = tmp_path / "trace.jsonl"
    robot = start_robot(ros_master, ARMADILLO, world=world, seed=world, logdir=tmp_path,
                        extra_args=["--trace", str(trace)])  # fmt: skip
    disp = start_dispatcher(ros_master, MAPPING, logdir=tmp_path)
    try:
        with _executor(compiled, disp.info["url"]) as ex:
            r = _run(compiled, ex, tmp_path / "episode.jsonl", seed=world, sims=5000,
                     max_steps=25, candidates="state")  # fmt: skip
        _, steps = _same_steps(tmp_path / "episode.jsonl", trace)
        assert r.reached_goal, r.reason
        assert steps and steps[-1]["done"] is True  # the robot's true world agrees
        assert not any(s["done"] for s in steps[:-1])  # and not earlier
        picks = [s for s in steps if s["action"].startswith("pick_unknown")]
        where = "corridor" if world == 1 else "outside_lab211"
        assert picks[-1]["action"].endswith(f"{where})") and picks[-1]["observation"] == "success"
    finally:
        disp.stop()
        robot.stop()
