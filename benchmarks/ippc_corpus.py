"""Run every IPPC 2011/2014 POMDP instance of rddlrepository through the whole pipeline.

For each of the 12 distinct domains x 10 instances: read the RDDL, ``check_model``, step the
reference interpreter from the initial belief, compile with numba, and play one full episode
(horizon 40) with POMCP against a simulated world. Prints one row per instance and a summary.

    .venv/bin/python benchmarks/ippc_corpus.py                      # all 120
    .venv/bin/python benchmarks/ippc_corpus.py --domains sysadmin --instances 1 10
    .venv/bin/python benchmarks/ippc_corpus.py --no-compile          # read/check/interpret only

Results are appended to ``--out`` (JSON lines) as they come, so ``--resume`` continues an
interrupted run. Cold numba compiles dominate the time (seconds to a minute per instance).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def run_one(folder: Path, k: int, args: argparse.Namespace) -> dict:
    from rospomdp.io.rddl import read_rddl
    from rospomdp.model import interpreter as it
    from rospomdp.model.check import check_model

    row: dict = {"instance": k, "status": "ok"}
    stage = "read"
    try:
        t = time.perf_counter()
        m = read_rddl(folder, k)
        row["read_s"] = round(time.perf_counter() - t, 3)
        g = m.grounding
        row.update(state=g.state.size, actions=len(g.actions), observ=g.observ.size)
        stage = "check"
        check_model(m)
        stage = "interpret"
        rng = np.random.default_rng(0)
        s = it.sample_initial_state(m, rng)
        for _ in range(args.steps):
            legal = [a for a in g.actions if it.is_legal(m, s, a)]
            s, _, _, done = it.step(m, s, legal[rng.integers(len(legal))], rng)
            if done:
                break
        if args.no_compile:
            return row
        stage = "compile"
        from rospomdp.compile import compile_model

        t = time.perf_counter()
        c = compile_model(m)
        row["compile_s"] = round(time.perf_counter() - t, 2)
        row["cache_hit"] = not c.generated
        stage = "episode"
        from rospomdp.execution.loop import Episode, EpisodeConfig
        from rospomdp.execution.world import SimulatedWorld
        from rospomdp.solvers import SolverConfig, make_planner

        t = time.perf_counter()
        planner = make_planner("pomcp", c, SolverConfig(seed=0))
        ep = Episode(
            c,
            planner,
            SimulatedWorld(c, seed=0),
            EpisodeConfig(seed=0, particles=args.particles, max_steps=m.horizon),
            budget=args.sims,
        )
        res = ep.run()
        row.update(
            episode_s=round(time.perf_counter() - t, 2),
            steps=res.steps,
            ret=round(res.total_reward, 2),
            end=res.reason,
        )
        if res.steps < m.horizon and not res.reached_goal and res.reason != "terminal":
            row["status"] = f"episode ended early: {res.reason}"
    except Exception as e:  # a benchmark reports every failure and goes on
        row["status"] = f"FAIL at {stage}: {type(e).__name__}: {' '.join(str(e).split())[:300]}"
        if args.verbose:
            traceback.print_exc()
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--domains", nargs="*", help="domain name prefixes (default: all 12)")
    ap.add_argument("--instances", nargs="*", type=int, default=list(range(1, 11)))
    ap.add_argument("--no-compile", action="store_true", help="read, check and interpret only")
    ap.add_argument("--steps", type=int, default=5, help="interpreter steps per instance")
    ap.add_argument("--sims", type=int, default=200, help="POMCP simulations per decision")
    ap.add_argument("--particles", type=int, default=200)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "runs" / "ippc_corpus.jsonl")
    ap.add_argument("--resume", action="store_true", help="skip instances already in --out")
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)

    from rospomdp.io.rddl.corpus import ippc_pomdp

    probs = [
        p
        for p in ippc_pomdp()
        if not args.domains or any(p.name.startswith(d) for d in args.domains)
    ]
    done: dict[tuple[str, int], dict] = {}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.resume and args.out.exists():
        for line in args.out.read_text().splitlines():
            r = json.loads(line)
            done[(r["domain"], r["instance"])] = r
    elif args.out.exists():
        args.out.unlink()
    rows = []
    t0 = time.perf_counter()
    hdr = (
        f"{'domain':26} {'inst':>4} {'S':>4} {'A':>5} {'O':>4} {'read s':>7} "
        f"{'compile s':>9} {'ep s':>6} {'steps':>5} {'return':>8}  status"
    )
    print(hdr)
    print("-" * len(hdr))
    for p in probs:
        for k in args.instances:
            r = done.get((p.name, k))
            if r is None:
                r = {"domain": p.name, **run_one(p.folder, k, args)}
                with args.out.open("a") as f:
                    f.write(json.dumps(r) + "\n")
            rows.append(r)
            print(
                f"{r['domain']:26} {k:>4} {r.get('state', ''):>4} {r.get('actions', ''):>5} "
                f"{r.get('observ', ''):>4} {r.get('read_s', ''):>7} "
                f"{r.get('compile_s', ''):>9} {r.get('episode_s', ''):>6} "
                f"{r.get('steps', ''):>5} {r.get('ret', ''):>8}  {r['status']}",
                flush=True,
            )
    ok = [r for r in rows if r["status"] == "ok"]
    print()
    print(
        f"{len(ok)}/{len(rows)} instances ok "
        f"({'read+check+interpret' if args.no_compile else 'read+check+interpret+compile+episode'})"
        f" in {time.perf_counter() - t0:.0f} s"
    )
    for r in rows:
        if r["status"] != "ok":
            print(f"  {r['domain']} {r['instance']}: {r['status']}")
    return 0 if len(ok) == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
