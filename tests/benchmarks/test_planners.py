"""benchmarks/planners.py measures both planners; quality.py runs DESPOT with its own flags."""

from __future__ import annotations

import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import planners  # noqa: E402
import quality  # noqa: E402

from rospomdp.solvers import DespotConfig, SolverConfig  # noqa: E402
from tests.solvers import pomdp_toys as T  # noqa: E402


def test_measure_both_planners_with_threads():
    m = T.findcan()
    for name in ("pomcp", "despot"):
        for th in (1, 2):
            r = planners.measure(m, name, th, 0.05, 1)
            assert r["best"] > 0 and r["median"] > 0
            assert (r["steps"] is not None) == (name == "despot")


def test_quality_despot_flags_reach_the_config():
    ns = quality.build_parser().parse_args(
        ["--planner", "despot", "--despot-scenarios", "64", "--despot-lower", "best", "--sims", "5"]
    )
    over = quality.solver_overrides(ns)
    assert over == {"despot": {"scenarios": 64, "lower": "best"}}
    cfg = SolverConfig.from_settings(over)
    assert cfg.despot == DespotConfig(scenarios=64, lower="best")
    spec = quality.sweep_spec(ns, ["rocksample_7_8"], "/nonexistent")
    job = spec.configs()[0].job(0, None, None)
    assert spec.planners[0].name == "rospomdp-despot"
    assert job.solver == "despot" and job.solver_config.despot == cfg.despot
