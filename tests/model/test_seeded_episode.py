"""The model/io refactoring keeps episodes: with a fixed seed, ARMadillo, RockSample(7,8) and
Tag play the action / observation / reward sequences recorded from the code before it (POMCP,
300 simulations per move, planner seed 3, episode seed 7, 10 steps)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rospomdp.execution.loop import EpisodeConfig
from rospomdp.execution.session import compile_path, run_one
from rospomdp.solvers.base import SolverConfig

ROOT = Path(__file__).resolve().parents[2]

#: model folder, world (None: sampled from the initial belief), recorded steps
RECORDED = {
    "armadillo": (
        ROOT / "examples" / "armadillo",
        1,
        [
            ("push_button(armadillo,near_elevator1,up)", "failure", -160.0),
            ("robot_navigation(armadillo,near_elevator1,auditorium)", "success", -120.0),
            ("robot_navigation(armadillo,auditorium,open_area)", "success", -120.0),
            ("robot_navigation(armadillo,open_area,auditorium)", "success", -120.0),
            ("robot_navigation(armadillo,auditorium,near_elevator1)", "success", -120.0),
            ("push_button(armadillo,near_elevator1,up)", "failure", -160.0),
            ("robot_navigation(armadillo,near_elevator1,corner_area)", "success", -120.0),
            ("robot_navigation(armadillo,corner_area,corridor)", "success", -120.0),
            ("robot_navigation(armadillo,corridor,near_elevator1)", "success", -120.0),
            ("robot_navigation(armadillo,near_elevator1,open_area)", "success", -120.0),
        ],
    ),
    "rocksample_7_8": (
        ROOT / "benchmarks" / "domains" / "rocksample_7_8",
        None,
        [
            ("east", "reading_good=false", 0.0),
            ("east", "reading_good=false", 0.0),
            ("north", "reading_good=false", 0.0),
            ("check(r3)", "reading_good=true", 0.0),
            ("check(r5)", "reading_good=false", 0.0),
            ("check(r6)", "reading_good=false", 0.0),
            ("check(r0)", "reading_good=false", 0.0),
            ("check(r2)", "reading_good=false", 0.0),
            ("check(r6)", "reading_good=true", 0.0),
            ("check(r4)", "reading_good=true", 0.0),
        ],
    ),
    "tag": (
        ROOT / "benchmarks" / "domains" / "tag",
        1,
        [
            ("west", "seen_x=0;seen_y=0;seen_opponent=false", -1.0),
            ("east", "seen_x=1;seen_y=0;seen_opponent=false", -1.0),
            ("east", "seen_x=2;seen_y=0;seen_opponent=false", -1.0),
            ("east", "seen_x=3;seen_y=0;seen_opponent=false", -1.0),
            ("north", "seen_x=3;seen_y=1;seen_opponent=false", -1.0),
            ("east", "seen_x=4;seen_y=1;seen_opponent=false", -1.0),
            ("east", "seen_x=5;seen_y=1;seen_opponent=false", -1.0),
            ("north", "seen_x=5;seen_y=2;seen_opponent=false", -1.0),
            ("east", "seen_x=6;seen_y=2;seen_opponent=false", -1.0),
            ("north", "seen_x=6;seen_y=3;seen_opponent=false", -1.0),
        ],
    ),
}


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_seeded_episode_unchanged(name: str, tmp_path: Path):
    folder, world, recorded = RECORDED[name]
    compiled = compile_path(folder, cache_dir=str(tmp_path / "cache"))
    steps: list[tuple[str, str | None, float | None]] = []
    run_one(
        compiled,
        "pomcp",
        SolverConfig(sims_per_move=300, time_per_move=None, seed=3),
        EpisodeConfig(seed=7, max_steps=10),
        world=world,
        on_step=lambda r: steps.append((r.action, r.observation, r.reward)),
    )
    assert steps == recorded
