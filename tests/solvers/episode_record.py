"""Seeded POMCP episodes on real models, recorded to ``data/pomcp_episodes.json``.

The recorded file pins the planner's decisions: a refactor of the search kernel must give the
same episode for the same seed (``test_same_episodes.py``). Regenerate it only when a change of
behaviour is intended::

    .venv/bin/python tests/solvers/episode_record.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parent / "data" / "pomcp_episodes.json"

#: (case name, model folder, world, SolverConfig overrides, max steps); the overrides cover
#: the kernel's branches: table leaves and priors, prior averaging, blind leaves, rollouts
#: without a table, the state-candidate mode and the reward-probe priors
CASES: list[tuple[str, str, int | None, dict[str, Any], int]] = [
    ("armadillo-w1", "examples/armadillo", 1, {}, 12),
    ("armadillo-w2-prior-states", "examples/armadillo", 2, {"prior_states": 4}, 12),
    ("armadillo-w1-blind", "examples/armadillo", 1, {"mdp_leaf": "blind"}, 8),
    (
        "rocksample78-P",
        "benchmarks/domains/rocksample_7_8",
        None,
        {"prior_visits": 10, "ucb_c_mode": "value", "ucb_c_scale": 0.2, "prior_states": 16},
        15,
    ),
    (
        "rocksample78-random-legal",
        "benchmarks/domains/rocksample_7_8",
        None,
        {"rollout": "random-legal", "ucb_c_mode": "return"},
        10,
    ),
    ("tag", "benchmarks/domains/tag", None, {}, 12),
    ("tag-state-candidates", "benchmarks/domains/tag", None, {"candidates": "state"}, 8),
]
SIMS = 400
SEED = 7


def record_case(name: str) -> dict[str, Any]:
    """Run case ``name`` and return its actions, observations and rewards."""
    from rospomdp.execution.loop import EpisodeConfig
    from rospomdp.execution.session import compile_path, run_one
    from rospomdp.solvers import SolverConfig

    _, folder, world, over, steps = next(c for c in CASES if c[0] == name)
    compiled = compile_path(ROOT / folder)
    cfg = SolverConfig.from_settings({"sims_per_move": SIMS, "seed": SEED, **over})
    ecfg = EpisodeConfig(seed=SEED, max_steps=steps, goal_belief=None)
    res = run_one(compiled, "pomcp", cfg, ecfg, world=world)
    return {
        "actions": [r.action for r in res.records],
        "observations": [r.observation for r in res.records],
        "rewards": [r.reward for r in res.records],
        "simulations": [int(r.planning.get("simulations", 0)) for r in res.records],
    }


def main() -> None:
    out = {name: record_case(name) for name, *_ in CASES}
    DATA.parent.mkdir(exist_ok=True)
    DATA.write_text(json.dumps(out, indent=1) + "\n")
    sys.stdout.write(f"wrote {DATA}\n")


if __name__ == "__main__":
    main()
