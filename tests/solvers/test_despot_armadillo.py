"""DESPOT on the ARMadillo task (PLP): it senses before it picks, reaches the goal in both
worlds and takes no invalid action, at a small deterministic budget."""

from __future__ import annotations

from pathlib import Path

import pytest

from rospomdp.execution.loop import EpisodeConfig
from rospomdp.execution.session import compile_path, run_one
from rospomdp.solvers import SolverConfig

ARM = Path(__file__).resolve().parents[2] / "examples" / "armadillo"


@pytest.mark.parametrize("world", [1, 2])
def test_despot_reaches_the_goal_without_invalid_actions(world):
    compiled = compile_path(ARM)
    res = run_one(
        compiled, "despot", SolverConfig(sims_per_move=200, seed=3), EpisodeConfig(seed=3),
        world=world,
    )  # fmt: skip
    obs = [r.observation for r in res.records]
    acts = [r.action for r in res.records]
    assert res.reached_goal and "invalid" not in obs
    first_pick = next(i for i, a in enumerate(acts) if a.startswith("pick"))
    assert any(a.startswith("sense") for a in acts[:first_pick])
