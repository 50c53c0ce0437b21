"""Running episodes from a model path: ``run`` one episode, ``evaluate`` many in parallel.

This is the library behind ``rospomdp run`` and ``rospomdp eval``; it never prints. ``evaluate``
runs whole seeded episodes on a backend (local processes or Ray tasks, ``backends.py``), each
compiling the model once from the on-disk cache, so results do not depend on scheduling.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from rospomdp.execution.executor import Executor
from rospomdp.execution.log import EpisodeLog, read_log
from rospomdp.execution.loop import (
    Episode,
    EpisodeConfig,
    EpisodeObserver,
    EpisodeResult,
    StepRecord,
)
from rospomdp.execution.stats import summarize, wilson
from rospomdp.execution.world import SimulatedWorld


def compile_path(
    path: str | Path, invalid_penalty: float | None = None, cache_dir: str | None = None
) -> Any:
    """Load, check and compile the model at ``path`` (compiled code comes from the cache)."""
    from rospomdp.compile import compile_model
    from rospomdp.io.loader import load_model
    from rospomdp.model.check import check_model

    options: dict[str, object] = {}
    if invalid_penalty is not None:
        options["invalid_penalty"] = invalid_penalty
    model = load_model(path, **options)
    check_model(model)
    return compile_model(model, cache_dir=cache_dir)


def make_planner(compiled: Any, solver: str, solver_config: Any) -> Any:
    from rospomdp.solvers import make_planner as _make

    return _make(solver, compiled, solver_config)


def run_one(
    compiled: Any,
    solver: str,
    solver_config: Any,
    config: EpisodeConfig,
    world: int | None = None,
    executor: Executor | None = None,
    log_path: str | Path | None = None,
    on_step: Callable[[StepRecord], None] | None = None,
    resume: str | Path | None = None,
    header_extra: dict[str, Any] | None = None,
    observer: EpisodeObserver | None = None,
) -> EpisodeResult:
    """One episode on ``executor`` (default: a simulated world of ``world``), watched by
    ``observer`` if given (e.g. ``rospomdp.ros.topics.TopicPublisher``)."""
    records = read_log(resume) if resume is not None else None
    if records is not None:
        head = records[0]
        cfg = head.get("config", {})
        config = replace(
            config,
            **{k: cfg[k] for k in ("seed", "particles", "max_steps", "goal_belief") if k in cfg},
        )
        world = head.get("world", world)
        log_path = resume
    planner = make_planner(compiled, solver, solver_config)
    if executor is None:
        executor = SimulatedWorld(compiled, seed=config.seed, world=world)
        if records is not None:
            _replay_world(executor, records)
    elog = EpisodeLog(log_path, append=records is not None)
    extra = {"world": world, "executor": type(executor).__name__, **(header_extra or {})}
    with elog:
        ep = Episode(
            compiled,
            planner,
            executor,
            config,
            elog,
            budget=None,
            on_step=on_step,
            header_extra=extra,
            observer=observer,
        )
        if records is not None:
            ep.replay(records)
        return ep.run()


def _replay_world(world: SimulatedWorld, records: list[dict[str, Any]]) -> None:
    """Put a simulated world back where the interrupted episode left it."""
    for r in records[1:]:
        state = r.get("world_state") if r.get("type") == "step" else None
        if state is not None:
            import numpy as np

            world.state = np.asarray(state, dtype=np.int64)
            world._out = np.empty_like(world.state)


@dataclass(frozen=True)
class EvalResult:
    episodes: int
    successes: int
    discounted: Any
    undiscounted: Any
    steps: Any
    planning_time: Any
    wall_time: float
    results: list[dict[str, Any]]

    def as_dict(self) -> dict[str, Any]:
        lo, hi = wilson(self.successes, self.episodes)
        return {
            "episodes": self.episodes,
            "successes": self.successes,
            "success_rate": self.successes / self.episodes if self.episodes else float("nan"),
            "success_rate_ci95": [lo, hi],
            "discounted_return": self.discounted.as_dict(),
            "undiscounted_return": self.undiscounted.as_dict(),
            "steps": self.steps.as_dict(),
            "planning_time_per_decision": self.planning_time.as_dict(),
            "wall_time": self.wall_time,
            "per_episode": self.results,
        }


# ---- many episodes --------------------------------------------------------------------------
def evaluate(
    path: str | Path,
    episodes: int,
    solver: str,
    solver_config: Any,
    config: EpisodeConfig,
    world: int | None = None,
    workers: int | None = None,
    invalid_penalty: float | None = None,
    cache_dir: str | None = None,
    log_dir: str | None = None,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
    backend: str = "local",
    address: str | None = None,
) -> EvalResult:
    """``episodes`` seeded episodes (seeds ``config.seed .. config.seed + episodes - 1``).

    ``backend`` is where they run: ``"local"`` processes (``workers`` of them, default the
    number of cores) or ``"ray"`` tasks (a local Ray with ``workers`` CPUs, or the cluster at
    ``address``); the same seeds give the same per-episode results on either
    (``rospomdp.execution.backends``).
    """
    from rospomdp.execution.backends import EpisodeJob, ModelSpec, make_backend

    workers = max(1, min(workers or (os.cpu_count() or 1), episodes))
    if log_dir:
        os.makedirs(log_dir, exist_ok=True)
    compile_path(path, invalid_penalty, cache_dir)  # compile once here so workers hit the cache
    spec = ModelSpec(os.path.abspath(path), invalid_penalty, cache_dir)
    jobs = [
        EpisodeJob(
            spec,
            solver,
            solver_config,
            replace(config, seed=config.seed + i),
            world,
            os.path.abspath(os.path.join(log_dir, f"episode-{config.seed + i}.jsonl"))
            if log_dir
            else None,
        )
        for i in range(episodes)
    ]
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    runner = make_backend(backend, workers, address)
    try:
        for _job, res in runner.run(jobs):
            results.append(res)
            if progress is not None:
                progress(len(results), episodes, res)
    finally:
        runner.close()
    results.sort(key=lambda r: r["seed"])
    return summarize_results(results, time.perf_counter() - t0)


def summarize_results(results: list[dict[str, Any]], wall_time: float) -> EvalResult:
    """An ``EvalResult`` of per-episode rows (sorted by seed by the caller)."""
    return EvalResult(
        len(results),
        sum(bool(r["reached_goal"]) for r in results),
        summarize([r["discounted_return"] for r in results]),
        summarize([r["total_reward"] for r in results]),
        summarize([float(r["steps"]) for r in results]),
        summarize([r["mean_planning_time"] for r in results]),
        wall_time,
        results,
    )
