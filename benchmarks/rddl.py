"""Steps per second: our compiled simulator vs pyRDDLGym's, side by side.

On sysadmin_pomdp, elevators_pomdp, traffic_pomdp and crossing_traffic_pomdp, instances 1 and
10. Both sides step the same (state, legal action) pairs, taken from random legal walks:
* compiled: the numba ``step`` called through its function pointer from a numba loop (as
  POMCP calls it), copying the pair's state in first;
* pyRDDLGym: ``RDDLSimulator.step`` on its tensors (``keep_tensors=True``), the pair's state
  written into ``subs`` first (``PyRDDLSim.set_state``; its cost is printed separately).
Target: compiled >= 1,000 x pyRDDLGym on every instance.

``--cold-compile`` instead times ``compile_model`` from an empty model cache, each case in a
fresh process (best of ``--repeats``; target: <= 5 s for every IPPC POMDP instance).

    .venv/bin/python benchmarks/rddl.py [--samples 1000000] [--pyrddl-steps 300] \
        [--only sysadmin:10 traffic:1]
    .venv/bin/python benchmarks/rddl.py --cold-compile --only elevators:10 traffic:10
    .venv/bin/python benchmarks/rddl.py --cold-compile --ippc 1 10      # all 12 domains
    git archive main src | tar -x -C /tmp/main && .venv/bin/python benchmarks/rddl.py \
        --cold-compile --repeats 2 --baseline-src /tmp/main/src --only elevators:10
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from simulator import loop_fp  # noqa: E402  (the same timing loop as benchmarks/simulator.py)

from rospomdp.compile import compile_model  # noqa: E402
from rospomdp.compile.rng import seed_stream  # noqa: E402
from rospomdp.io.rddl import read_rddl  # noqa: E402
from rospomdp.io.rddl.corpus import problem  # noqa: E402
from rospomdp.io.rddl.pyrddl import PyRDDLSim  # noqa: E402

TARGET = 1000
CASES = [
    ("sysadmin", 1),
    ("sysadmin", 10),
    ("elevators", 1),
    ("elevators", 10),
    ("traffic", 1),
    ("traffic", 10),
    ("crossing_traffic", 1),
    ("crossing_traffic", 10),
]


def pairs(c, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    """``n`` (state, legal action) pairs from random legal walks of the compiled model."""
    rng = np.random.default_rng(seed)
    stream = seed_stream(seed, 7)
    s, out = c.new_state(), c.new_state()
    c.init(s, stream)
    S, A = [], []
    t = 0
    while len(S) < n:
        legal = [a for a in range(c.n_actions) if c.legal(s, a)]
        a = legal[rng.integers(len(legal))]
        S.append(s.copy())
        A.append(a)
        _, _, done = c.step(s, a, out, stream)
        s, out = out, s
        t += 1
        if done or t >= c.horizon:
            c.init(s, stream)
            t = 0
    return np.ascontiguousarray(np.array(S, dtype=np.int64)), np.array(A, dtype=np.int64)


COLD = r"""
import json, sys, time
from rospomdp.compile import compile_model
from rospomdp.io.rddl import read_rddl
from rospomdp.io.rddl.corpus import problem
m = read_rddl(problem(sys.argv[1]).folder, int(sys.argv[2]))
t, c = time.perf_counter(), time.process_time()
cm = compile_model(m, cache_dir=sys.argv[3])
print(json.dumps({"wall": time.perf_counter() - t, "cpu": time.process_time() - c,
                  "generated": cm.generated, "hits": cm.cache_hits,
                  "S": cm.state_size, "A": cm.n_actions}))
"""


def _cold_once(src: Path, name: str, k: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src)}
    with tempfile.TemporaryDirectory() as d:
        res = subprocess.run(
            [sys.executable, "-c", COLD, f"{name}_pomdp", str(k), d],
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
            check=True,
        )
    run = json.loads(res.stdout.strip().splitlines()[-1])
    assert run["generated"] and run["hits"] == 0, run
    return run


def cold_compile(cases: list[tuple[str, int]], repeats: int, baseline: Path | None) -> int:
    """``compile_model`` from an empty cache, each case in a fresh process; with a baseline
    source tree, both trees alternate run by run (best of ``repeats`` each)."""
    trees = [("this", ROOT / "src")] + ([("baseline", baseline)] if baseline else [])
    print(
        f"{'instance':26} {'S':>4} {'A':>4} "
        + " ".join(f"{label + ' wall s':>15} {label + ' CPU s':>15}" for label, _ in trees)
        + (f" {'CPU ratio':>10}" if baseline else "")
        + f"  (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
    )
    worst = worst_cpu = 0.0
    for name, k in cases:
        runs: dict[str, list[dict]] = {label: [] for label, _ in trees}
        for _ in range(repeats):
            for label, src in trees:
                runs[label].append(_cold_once(src, name, k))
        best = {
            lb: (min(r["wall"] for r in rs), min(r["cpu"] for r in rs)) for lb, rs in runs.items()
        }
        worst = max(worst, best["this"][0])
        worst_cpu = max(worst_cpu, best["this"][1])
        first = runs["this"][0]
        cols = " ".join(f"{best[lb][0]:>15.2f} {best[lb][1]:>15.2f}" for lb, _ in trees)
        ratio = f" {best['this'][1] / best['baseline'][1]:>10.2f}" if baseline else ""
        print(
            f"{name + '_pomdp ' + str(k):26} {first['S']:>4} {first['A']:>4} {cols}{ratio}",
            flush=True,
        )
    print(f"\nslowest cold compile: {worst:.2f} s wall, {worst_cpu:.2f} s CPU (target <= 5 s)")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--pyrddl-steps", type=int, default=300)
    ap.add_argument("--pairs", type=int, default=256)
    ap.add_argument(
        "--only",
        nargs="*",
        default=None,
        metavar="NAME:K",
        help="run only these cases, e.g. sysadmin:10 traffic:1 (default: all 8)",
    )
    ap.add_argument("--cold-compile", action="store_true", help="time cold compiles only")
    ap.add_argument("--repeats", type=int, default=1, help="cold compiles per case (best of)")
    ap.add_argument(
        "--baseline-src",
        type=Path,
        help="with --cold-compile: also time the rospomdp package under this src folder "
        "(e.g. an export of another branch), alternating with this one",
    )
    ap.add_argument(
        "--ippc",
        type=int,
        nargs="*",
        metavar="K",
        help="with --cold-compile: every IPPC POMDP domain at these instances (e.g. 1 10)",
    )
    args = ap.parse_args()
    cases = CASES if not args.only else [(x.split(":")[0], int(x.split(":")[1])) for x in args.only]
    if args.ippc:
        from rospomdp.io.rddl.corpus import ippc_pomdp

        names = [p.name.removesuffix("_pomdp") for p in ippc_pomdp()]
        cases = [(n, k) for n in names for k in args.ippc]
    if args.cold_compile:
        return cold_compile(cases, args.repeats, args.baseline_src)
    logging.basicConfig(level=logging.ERROR)
    print(
        f"{'instance':26} {'S':>4} {'A':>4} {'compiled steps/s':>17} "
        f"{'pyRDDLGym steps/s':>18} {'(+set_state)':>13} {'ratio':>8}"
    )
    worst = None
    for name, k in cases:
        p = problem(name)
        m = read_rddl(p.folder, k)
        c = compile_model(m)
        S, A = pairs(c, args.pairs, seed=k)
        s, out = c.new_state(), c.new_state()
        rng = seed_stream(1, 2)
        loop_fp(c.step, S, A, 1000, s, out, rng)  # warm up
        t = time.perf_counter()
        loop_fp(c.step, S, A, args.samples, s, out, rng)
        ours = args.samples / (time.perf_counter() - t)

        ref = PyRDDLSim(p.folder, k, seed=0)
        states = [c.state_to_dict(S[j]) for j in range(len(A))]
        acts = [ref.actions_for(c.ground_actions[A[j]]) for j in range(len(A))]
        n = args.pyrddl_steps
        t = time.perf_counter()
        for i in range(n):
            ref.set_state(states[i % len(A)])
        t_set = time.perf_counter() - t
        t = time.perf_counter()
        for i in range(n):
            ref.set_state(states[i % len(A)])
            ref.sim.step(acts[i % len(A)])
        t_all = time.perf_counter() - t
        theirs = n / max(t_all - t_set, 1e-9)
        theirs_set = n / t_all
        ratio = ours / theirs_set
        worst = ratio if worst is None else min(worst, ratio)
        print(
            f"{m.name:26} {c.state_size:>4} {c.n_actions:>4} {ours:>17,.0f} {theirs:>18,.0f} "
            f"{theirs_set:>13,.0f} {ratio:>7,.0f}x",
            flush=True,
        )
    print(
        f"\nworst ratio (compiled vs pyRDDLGym step incl. set_state): {worst:,.0f}x "
        f"(target {TARGET:,}x) -> {'PASS' if worst and worst >= TARGET else 'FAIL'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
