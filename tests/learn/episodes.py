"""Episodes of the small model through the real loop and log writer, with a policy that picks
uniformly among a few ground actions (it ignores what it observes, so the logs are an honest
sample of every skill)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rospomdp.execution.log import EpisodeLog
from rospomdp.execution.loop import Episode, EpisodeConfig
from rospomdp.execution.world import SimulatedWorld, WorldSpec

ACTIONS = ("move(r,a,b)", "move(r,b,a)", "look(r,a)", "look(r,b)", "grab(r,a)", "grab(r,b)")


class _Info:
    def to_dict(self, top: int = 5) -> dict[str, Any]:
        return {}


class RandomPolicy:
    """A ``Planner`` stand-in: uniform over ``ACTIONS``, seeded."""

    def __init__(self, compiled: Any, seed: int):
        self.ids = [list(compiled.action_names).index(a) for a in ACTIONS]
        self._rng = np.random.default_rng(seed)

    def plan(self, belief: Any, budget: Any, depth: Any = None) -> tuple[int, _Info]:
        return int(self._rng.choice(self.ids)), _Info()

    def update(self, a: int, o: int) -> None:
        pass

    def reset(self) -> None:
        pass


def run_episodes(
    compiled: Any, true_model: str | None, seeds: range, log_dir: Path, max_steps: int = 12
) -> list[Path]:
    log_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed in seeds:
        world = SimulatedWorld(compiled, seed, WorldSpec(None, true_model))
        path = log_dir / f"episode-{seed}.jsonl"
        cfg = EpisodeConfig(seed=seed, particles=16, max_steps=max_steps, goal_belief=None)
        with EpisodeLog(path) as elog:
            ep = Episode(compiled, RandomPolicy(compiled, seed), world, cfg, elog)
            ep.run()
        paths.append(path)
    return paths
