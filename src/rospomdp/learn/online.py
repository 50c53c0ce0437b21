"""Learning while acting: plan K episodes, refit the model from every log so far, repeat.

Each block of ``every`` episodes runs through ``execution.session.evaluate`` with the newest
model; after it, ``learn`` refits the *original* model (priors centred on its values) from all
logs so far (logs of the refitted models are accepted by their hashes) and the next block plans
with the refitted model. Everything lands in ``work_dir``: each block's logs and each refitted
model, so every point of the learning curve can be traced to its episodes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from rospomdp.learn.api import learn, write_learned


def learn_while_acting(
    path: str | Path,
    episodes: int,
    every: int,
    solver: str,
    solver_config: Any,
    config: Any,
    work_dir: str | Path,
    world: Any = None,
    workers: int | None = None,
    invalid_penalty: float | None = None,
    cache_dir: str | None = None,
    prior_strength: float = 10.0,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Blocks of ``every`` seeded episodes (seeds continue across blocks); the learning curve."""
    from rospomdp.execution.session import compile_path, evaluate

    work = Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    current = Path(path)
    hashes: set[str] = set()
    logs: list[str | Path] = []
    blocks: list[dict[str, Any]] = []
    n_blocks = math.ceil(episodes / every)
    for b in range(n_blocks):
        n = min(every, episodes - b * every)
        seed = config.seed + b * every
        log_dir = work / f"block-{b + 1:03d}-logs"
        hashes.add(compile_path(current, invalid_penalty, cache_dir).model_hash)
        res = evaluate(
            current,
            n,
            solver,
            solver_config,
            replace(config, seed=seed),
            world=world,
            workers=workers,
            invalid_penalty=invalid_penalty,
            cache_dir=cache_dir,
            log_dir=str(log_dir),
            progress=progress,
        )
        logs.append(log_dir)
        d = res.as_dict()
        block: dict[str, Any] = {
            "block": b + 1,
            "episodes": n,
            "seeds": [seed, seed + n - 1],
            "model": str(current),
            "logs": str(log_dir),
            "success_rate": d["success_rate"],
            "discounted_return": d["discounted_return"],
        }
        result = learn(path, logs, prior_strength, hashes, invalid_penalty, cache_dir=cache_dir)
        out = work / f"model-after-block-{b + 1:03d}"
        if out.exists():
            import shutil

            shutil.rmtree(out)
        write_learned(result, out)
        block["refit"] = str(out)
        block["parameters"] = result.values()
        block["skipped_logs"] = [str(p) for p in result.problems]
        blocks.append(block)
        current = out
    return {
        "model": str(path),
        "episodes": episodes,
        "learn_every": every,
        "prior_strength": prior_strength,
        "work_dir": str(work),
        "blocks": blocks,
    }
