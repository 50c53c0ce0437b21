"""POMCP and DESPOT side by side: simulations (POMCP) / trials (DESPOT) per second, simulator
steps per second (DESPOT), and the scaling with threads, in one run.

Each cell plans from the model's initial belief (80 particles) for ``--seconds`` of wall clock
(threads need the wall clock: CPU seconds would count each thread's own), with a fresh planner
per repeat, best and median over ``--repeats``. The speed-up column is the N-thread rate over
the 1-thread rate of the same planner, measured in the same run; "cores used" is the
process's CPU seconds per wall second, so a speed-up below the thread count shows whether
the threads lacked free cores (a shared machine) or work. The load average is printed first.

    .venv/bin/python benchmarks/planners.py [--model examples/armadillo]
        [--model benchmarks/domains/rocksample_7_8] [--threads 1 2] [--seconds 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def measure(compiled: Any, planner: str, threads: int, seconds: float, repeats: int) -> dict:
    from rospomdp.belief import ParticleBelief
    from rospomdp.compile.rng import seed_stream
    from rospomdp.solvers import SolverConfig, make_planner
    from rospomdp.solvers import despot_kernel as D

    belief = ParticleBelief.from_initial(compiled, 80, seed_stream(0))
    cfg = SolverConfig(seed=0, threads=threads)
    rates, steps, cores, converged = [], [], [], 0
    make_planner(planner, compiled, cfg).plan(belief, 50)  # load the kernels, build the table
    for r in range(repeats):
        p = make_planner(planner, compiled, SolverConfig(seed=r, threads=threads))
        cpu = time.process_time()
        _, info = p.plan(belief, float(seconds))
        cores.append((time.process_time() - cpu) / info.wall_time)
        rates.append(info.simulations / info.wall_time)
        if planner == "despot":
            n = sum(int(w.tree.cnt[D.C_STEPS]) for w in p.workers)
            steps.append(n / info.wall_time)
            converged += info.wall_time < 0.9 * seconds  # the root's gap closed first
    return {
        "best": max(rates),
        "median": statistics.median(rates),
        "steps": statistics.median(steps) if steps else None,
        "cores": statistics.median(cores),
        "converged": converged,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", action="append", default=None, help="model folder (repeatable)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--seconds", type=float, default=2.0, help="wall seconds per plan call")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--planners", nargs="+", default=["pomcp", "despot"])
    args = ap.parse_args()
    from rospomdp.execution.session import compile_path

    models = args.model or [str(ROOT / "examples" / "armadillo")]
    print(
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
        f"{args.seconds:g} s wall per plan, {args.repeats} repeats"
    )
    for model in models:
        compiled = compile_path(model)
        print(f"\n{Path(model).name}: {compiled.n_actions} actions, state of {compiled.state_size}")
        print(
            f"  {'planner':8} {'threads':>7} {'per second (best)':>18} {'(median)':>10} "
            f"{'speed-up':>9} {'cores used':>10} {'sim steps/s':>12}"
        )
        for planner in args.planners:
            unit = "sims" if planner == "pomcp" else "trials"
            base = None
            for th in args.threads:
                m = measure(compiled, planner, th, args.seconds, args.repeats)
                base = base or m["median"]
                steps = f"{m['steps']:>12,.0f}" if m["steps"] is not None else f"{'':>12}"
                note = (
                    f"  ({m['converged']} of {args.repeats} closed the gap early)"
                    if m["converged"]
                    else ""
                )
                print(
                    f"  {planner:8} {th:>7} {m['best']:>12,.0f} {unit:<5} {m['median']:>10,.0f} "
                    f"{m['median'] / base:>8.2f}x {m['cores']:>10.2f} {steps}{note}"
                )


if __name__ == "__main__":
    main()
