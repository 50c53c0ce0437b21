"""The model/io refactoring keeps episodes: ARMadillo with a fixed seed plays the action /
observation / reward sequence recorded from the code before it (same planner settings)."""

from __future__ import annotations

from pathlib import Path

from rospomdp.execution.loop import EpisodeConfig
from rospomdp.execution.session import compile_path, run_one
from rospomdp.solvers.base import SolverConfig

ARMADILLO = Path(__file__).resolve().parents[2] / "examples" / "armadillo"

#: recorded with sims_per_move=300, seed=3, episode seed 7, world 1, 10 steps
RECORDED = [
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
]


def test_armadillo_seeded_episode_unchanged(tmp_path: Path):
    compiled = compile_path(ARMADILLO, cache_dir=str(tmp_path / "cache"))
    steps: list[tuple[str, str | None, float | None]] = []
    run_one(
        compiled,
        "pomcp",
        SolverConfig(sims_per_move=300, time_per_move=None, seed=3),
        EpisodeConfig(seed=7, max_steps=10),
        world=1,
        on_step=lambda r: steps.append((r.action, r.observation, r.reward)),
    )
    assert steps == RECORDED
