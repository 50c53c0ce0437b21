"""Speed of the reference interpreter (``model.interpreter``), this checkout beside another tree.

Each round runs, in a fresh process per tree (alternating), seeded walks of ``interpreter.step``
with uniformly drawn legal actions on ARMadillo, RockSample(7,8) and Tag, and reports steps per
second of CPU time; the best of ``--rounds`` per tree and model is printed with the ratio.

    git archive main src | tar -x -C /tmp/base && \\
        nice -n 15 .venv/bin/python benchmarks/interpreter.py --baseline-src /tmp/base/src
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = {
    "armadillo": ROOT / "examples/armadillo",
    "rocksample_7_8": ROOT / "benchmarks/domains/rocksample_7_8",
    "tag": ROOT / "benchmarks/domains/tag",
}


def measure(steps: int) -> dict[str, float]:
    """Steps per CPU second of each model's walk (the rospomdp on ``sys.path``)."""
    import numpy as np

    from rospomdp.io.loader import load_model
    from rospomdp.model import interpreter as interp

    out = {}
    for name, path in MODELS.items():
        model = load_model(path)
        acts = model.grounding.actions
        rng = np.random.default_rng(0)
        s = interp.sample_initial_state(model, rng)
        t0 = time.process_time()
        for _ in range(steps):
            legal = [a for a in acts if interp.is_legal(model, s, a)]
            a = legal[int(rng.integers(len(legal)))]
            s, _, _, done = interp.step(model, s, a, rng)
            if done:
                s = interp.sample_initial_state(model, rng)
        out[name] = steps / (time.process_time() - t0)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-src", type=Path, required=True, help="the other tree's src")
    ap.add_argument("--src", type=Path, default=ROOT / "src", help="this tree's src folder")
    ap.add_argument("--steps", type=int, default=300, help="steps per model and round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.measure:
        sys.path.insert(0, str(args.src.resolve()))
        print(json.dumps(measure(args.steps)))
        return 0
    best: dict[str, dict[str, float]] = {"base": {}, "this": {}}
    for _ in range(args.rounds):
        for label, src in (("base", args.baseline_src), ("this", args.src)):
            env = {**os.environ, "PYTHONPATH": str(src.resolve())}
            cmd = [sys.executable, __file__, "--measure", "--src", str(src.resolve())]
            cmd += ["--baseline-src", str(src), "--steps", str(args.steps)]
            res = json.loads(subprocess.run(cmd, env=env, capture_output=True, check=True).stdout)
            for k, v in res.items():
                best[label][k] = max(best[label].get(k, 0.0), v)
    print(f"{'model':16} {'base steps/s':>13} {'this steps/s':>13} {'this/base':>10}")
    for k in MODELS:
        b, t = best["base"][k], best["this"][k]
        print(f"{k:16} {b:13.0f} {t:13.0f} {t / b:10.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
