"""Model learning on ARMadillo: the paper's model planning in a world that differs from it.

True world ``examples/armadillo-true-world`` (sense accuracy 0.65, pick 0.75, navigation 0.85;
runtimes uniform/normal with known parameters) against the paper's model (0.8, 0.93, 0.93).
Prints, side by side in one run:

1. estimates from N episodes planned with the paper's model: old, new, truth, |error|;
2. refitted runtime parameters against the true ones (relative error);
3. mean discounted return in the true world of the paper's model, the learned model and the
   true model, on the same seeds, with the paired difference learned - paper and its s.e.;
4. with ``--learn-every K``: the learning curve of ``eval --learn-every``.

    .venv/bin/python benchmarks/learn_armadillo.py --episodes 200 --sims 5000 --workers 1
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from rospomdp.execution.loop import EpisodeConfig
from rospomdp.execution.session import evaluate
from rospomdp.execution.world import WorldSpec
from rospomdp.learn.api import learn, write_learned
from rospomdp.learn.online import learn_while_acting
from rospomdp.solvers.base import PomcpConfig, SolverConfig

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "examples" / "armadillo"
TRUE = ROOT / "examples" / "armadillo-true-world"
TRUTH = {
    "pick_unknown.success_probability": 0.75,
    "place_unknown.success_probability": 0.93,
    "push_button.success_probability": 0.93,
    "robot_navigation.success_probability": 0.85,
    "sense_object.failure_to_observe_probability": 0.01,
    "sense_object.probability_given_observed_value": 0.65,
}


def run(model: Path, n: int, seed: int, args: argparse.Namespace, log_dir: Path | None) -> dict:
    scfg = SolverConfig(
        sims_per_move=args.sims,
        time_per_move=None,
        pomcp=PomcpConfig(root_particles=args.root_particles),
    )
    res = evaluate(
        model,
        n,
        "pomcp",
        scfg,
        EpisodeConfig(seed=seed),
        world=WorldSpec(None, str(TRUE)),
        workers=args.workers,
        log_dir=str(log_dir) if log_dir else None,
    )
    return res.as_dict()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--sims", type=int, default=5000)
    p.add_argument("--root-particles", type=int, default=1000)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--seed", type=int, default=10_000)
    p.add_argument("--prior-strength", type=float, default=10.0)
    p.add_argument("--learn-every", type=int, default=None)
    p.add_argument("--skip-compare", action="store_true")
    p.add_argument("--json", default=None, help="write every figure to this file")
    args = p.parse_args()
    work = Path(tempfile.mkdtemp(prefix="learn-armadillo-"))
    out: dict = {"args": vars(args)}
    try:
        logs = work / "logs"
        run(PAPER, args.episodes, args.seed, args, logs)
        result = learn(PAPER, [logs], args.prior_strength)
        learned = work / "learned"
        write_learned(result, learned)
        print(f"{args.episodes} episodes, paper's model in the true world, {args.sims} sims/move")
        print(f"{'parameter':<48} {'old':>6} {'new':>7} {'truth':>6} {'|err|':>6}  95% interval")
        errs = []
        for r in result.params:
            t = TRUTH[r["parameter"]]
            e = abs(r["new"] - t)
            if r["exercised"]:
                errs.append(e)
            lo, hi = r["ci95"]
            print(
                f"{r['parameter']:<48} {r['old']:>6.3f} {r['new']:>7.4f} {t:>6.3f} {e:>6.4f}  "
                f"{lo:.3f}..{hi:.3f} {'covers' if lo <= t <= hi else 'MISSES'}  n={r['events']:.0f}"
            )
        print(f"mean absolute error over exercised parameters: {np.mean(errs):.4f}")
        out["params"] = result.params
        out["mae"] = float(np.mean(errs))
        from rospomdp.execution.world import runtimes_of_model
        from rospomdp.io.loader import load_model

        truth_rt = runtimes_of_model(load_model(TRUE))
        print(f"\n{'runtime parameter':<58} {'new':>8} {'truth':>8} {'rel err':>8}")
        rel = []
        for r in result.runtimes:
            if r["note"]:
                continue
            plp, what, fam, tag = r["parameter"].split(".")
            t = dict(truth_rt[(plp, what.replace("runtime_given_", ""))].params)[tag]
            e = abs(r["new"] - t) / max(abs(t), 1e-9)
            rel.append(e)
            print(f"{r['parameter']:<58} {r['new']:>8.3f} {t:>8.3f} {e:>8.3%}")
        out["runtimes"] = result.runtimes
        out["runtime_max_rel_err"] = max(rel) if rel else None
        if not args.skip_compare:
            seed2 = args.seed + 100_000
            rows = {}
            for name, model in (("paper", PAPER), ("learned", learned), ("true", TRUE)):
                rows[name] = run(model, args.episodes, seed2, args, None)
            print(f"\nin the true world, {args.episodes} episodes each, same seeds")
            for name, d in rows.items():
                r = d["discounted_return"]
                print(
                    f"  {name:<8} success {d['success_rate']:.3f}  "
                    f"return {r['mean']:+.1f} ± {r['stderr']:.1f}"
                )
            a = {e["seed"]: e["discounted_return"] for e in rows["learned"]["per_episode"]}
            b = {e["seed"]: e["discounted_return"] for e in rows["paper"]["per_episode"]}
            diff = np.array([a[s] - b[s] for s in a])
            se = diff.std(ddof=1) / math.sqrt(len(diff))
            print(
                f"  learned - paper: {diff.mean():+.1f} ± {se:.1f} (s.e.), {diff.mean() / se:.2f} s.e."
            )
            out["compare"] = {
                k: {kk: v[kk] for kk in ("success_rate", "discounted_return")}
                for k, v in rows.items()
            }
            out["learned_minus_paper"] = {"mean": float(diff.mean()), "stderr": float(se)}
        if args.learn_every:
            curve = learn_while_acting(
                PAPER,
                args.episodes,
                args.learn_every,
                "pomcp",
                SolverConfig(
                    sims_per_move=args.sims,
                    time_per_move=None,
                    pomcp=PomcpConfig(root_particles=args.root_particles),
                ),
                EpisodeConfig(seed=args.seed + 200_000),
                work / "online",
                world=WorldSpec(None, str(TRUE)),
                workers=args.workers,
                prior_strength=args.prior_strength,
            )
            print(f"\nlearning while acting, refit every {args.learn_every} episodes")
            for b in curve["blocks"]:
                r = b["discounted_return"]
                print(
                    f"  block {b['block']:>3}  success {b['success_rate']:.3f}  "
                    f"return {r['mean']:+8.1f} ± {r['stderr']:.1f}"
                )
            out["learning_curve"] = [
                {k: b[k] for k in ("block", "success_rate", "discounted_return", "parameters")}
                for b in curve["blocks"]
            ]
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
