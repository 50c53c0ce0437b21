"""Running episodes from a model path: ``run`` one episode, ``evaluate`` many in parallel.

This is the library behind ``rospomdp run`` and ``rospomdp eval``; it never prints. Workers of
``evaluate`` are separate processes (spawned, one model compile each, served from the on-disk
cache), each running whole seeded episodes, so results do not depend on scheduling.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from rospomdp.execution.executor import Executor
from rospomdp.execution.log import EpisodeLog, read_log
from rospomdp.execution.loop import Episode, EpisodeConfig, EpisodeResult, StepRecord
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
) -> EpisodeResult:
    """One episode on ``executor`` (default: a simulated world of ``world``)."""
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


# ---- process pool -------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _init_worker(path: str, invalid_penalty: float | None, cache_dir: str | None) -> None:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    _WORKER["compiled"] = compile_path(path, invalid_penalty, cache_dir)


def _episode_job(
    seed: int,
    solver: str,
    solver_config: Any,
    config: EpisodeConfig,
    world: int | None,
    log_dir: str | None,
) -> dict[str, Any]:
    compiled = _WORKER["compiled"]
    cfg = replace(config, seed=seed)
    scfg = replace(solver_config, seed=seed)
    log_path = os.path.join(log_dir, f"episode-{seed}.jsonl") if log_dir else None
    r = run_one(compiled, solver, scfg, cfg, world=world, log_path=log_path)
    pt = r.planning_times
    return {
        "seed": seed,
        "reached_goal": r.reached_goal,
        "discounted_return": r.discounted_return,
        "total_reward": r.total_reward,
        "steps": r.steps,
        "reason": r.reason,
        "mean_planning_time": sum(pt) / len(pt) if pt else 0.0,
        "actions": [rec.action for rec in r.records],
        "observations": [rec.observation for rec in r.records],
    }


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
) -> EvalResult:
    """``episodes`` seeded episodes (seeds ``config.seed .. config.seed + episodes - 1``)."""
    workers = max(1, min(workers or (os.cpu_count() or 1), episodes))
    if log_dir:
        os.makedirs(log_dir, exist_ok=True)
    compile_path(path, invalid_penalty, cache_dir)  # compile once here so workers hit the cache
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    ctx = get_context("spawn")
    with ProcessPoolExecutor(
        workers,
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(str(path), invalid_penalty, cache_dir),
    ) as pool:
        futs = [
            pool.submit(
                _episode_job, config.seed + i, solver, solver_config, config, world, log_dir
            )
            for i in range(episodes)
        ]
        for f in as_completed(futs):
            res = f.result()
            results.append(res)
            if progress is not None:
                progress(len(results), episodes, res)
    results.sort(key=lambda r: r["seed"])
    return EvalResult(
        episodes,
        sum(r["reached_goal"] for r in results),
        summarize([r["discounted_return"] for r in results]),
        summarize([r["total_reward"] for r in results]),
        summarize([float(r["steps"]) for r in results]),
        summarize([r["mean_planning_time"] for r in results]),
        time.perf_counter() - t0,
        results,
    )
