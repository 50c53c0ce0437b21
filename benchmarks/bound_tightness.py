"""How tight the model-derived upper bounds are against the exact MDP table.

For each model, from its initial belief (``--particles`` draws), the mean over the particles of
the fully observable MDP value V(s, D) (the table: exact where the dynamics are deterministic),
of the additive abstraction's bound (``solvers/abstraction.py``) at several component sizes,
and of the Rmax bound ``max(Rmax, 0) (1 - gamma^D) / (1 - gamma)`` with the proven ``Rmax``.
Every abstraction value is also checked against the table state by state (``violations``
counts states where the bound is below the table's value by more than 1e-9: with sampled
stochastic transitions, sampling noise, not a failure of the bound).

    .venv/bin/python benchmarks/bound_tightness.py                 # RS(7,8), RS(11,11), Tag, ARMadillo
    .venv/bin/python benchmarks/bound_tightness.py --model examples/armadillo --depth 15
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from rospomdp.compile.rng import seed_stream  # noqa: E402
from rospomdp.execution.session import compile_path  # noqa: E402
from rospomdp.solvers import abstraction as A  # noqa: E402
from rospomdp.solvers.mdp_heuristic import MDPHeuristic  # noqa: E402
from rospomdp.solvers.tables import M_STATES, abstract_value, legal_cache  # noqa: E402

MODELS = {
    "rocksample_7_8": (ROOT / "benchmarks/domains/rocksample_7_8", 90, 1 << 15),
    "rocksample_11_11": (ROOT / "benchmarks/domains/rocksample_11_11", 90, 1 << 18),
    "tag": (ROOT / "benchmarks/domains/tag", 90, 1 << 15),
    "armadillo": (ROOT / "examples/armadillo", 15, 1 << 15),
}


def measure(path: Path, depth: int, table_states: int, sizes: list[int], n: int) -> dict:
    m = compile_path(str(path))
    rng = seed_stream(11)
    parts = np.empty((n, m.state_size), np.int64)
    for i in range(n):
        m.init(parts[i], rng)
    h = MDPHeuristic(m.state_size, depth, table_states, 16, table_states * 128)
    lc = legal_cache(m.n_actions, 1 << 16)
    if h.extend(m, parts, m.discount, 0, lc) < 0:
        raise SystemExit(f"{path}: the MDP table does not fit {table_states} states")
    tab = h.table
    v = [tab.vtab[h.index(s), depth] for s in parts]
    g = m.discount
    out = {
        "model": str(path.relative_to(ROOT)),
        "depth": depth,
        "particles": n,
        "table_states": int(tab.mc[M_STATES]),
        "table_mean": float(np.mean(v)),
        "abstractions": [],
    }
    rmax = None
    for size in sizes:
        t0 = time.process_time()
        ab = A.build(m, parts[0], depth, size, 16, 0)
        secs = time.process_time() - t0
        rmax = ab.rmax
        row = {"max_states": size, "reason": ab.reason, "sizes": ab.sizes, "cpu_s": round(secs, 2)}
        if ab.table.mc[0] > 0:
            u = [abstract_value(ab.table, s, depth) for s in parts]
            row["mean"] = float(np.mean(u))
            bad = 0
            for k in range(int(tab.mc[M_STATES])):
                for left in (1, depth // 3, depth):
                    if abstract_value(ab.table, tab.states[k], left) < tab.vtab[k, left] - 1e-9:
                        bad += 1
            row["violations"] = bad
        out["abstractions"].append(row)
    out["rmax"] = rmax
    if rmax is not None:
        out["rmax_bound"] = max(rmax, 0.0) * (1 - g**depth) / (1 - g)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", action="append", help="a model folder (default: the four)")
    ap.add_argument("--depth", type=int, default=None, help="steps to go D")
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--sizes", default="1024,8192,32768", help="abstraction component sizes to try")
    ap.add_argument("--json", type=Path, default=None)
    ns = ap.parse_args()
    sizes = [int(x) for x in ns.sizes.split(",")]
    todo = []
    if ns.model:
        for p in ns.model:
            todo.append((Path(p).resolve(), ns.depth or 90, 1 << 18))
    else:
        todo = [(p, ns.depth or d, t) for p, d, t in MODELS.values()]
    rows = []
    print(
        "| model | D | table states | table mean V | abstraction (max states: mean, components) | Rmax | Rmax bound |"
    )
    print("|---|---|---|---|---|---|---|")
    for path, depth, tstates in todo:
        r = measure(path, depth, tstates, sizes, ns.particles)
        rows.append(r)
        abs_txt = "; ".join(
            f"{a['max_states']}: {a['mean']:.2f} ({a['sizes'][0]}, {a['violations']} below)"
            if "mean" in a
            else f"{a['max_states']}: none ({a['reason']})"
            for a in r["abstractions"]
        )
        rb = f"{r['rmax_bound']:.2f}" if "rmax_bound" in r else "–"
        print(
            f"| {r['model']} | {depth} | {r['table_states']:,} | {r['table_mean']:.2f} | "
            f"{abs_txt} | {r['rmax']} | {rb} |",
            flush=True,
        )
    if ns.json:
        ns.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
