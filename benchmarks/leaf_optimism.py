"""How optimistic the MDP-table leaf is: the mean fully observable value V(s) over the
initial belief of each benchmark domain, next to the best known value of the POMDP.

A new POMCP leaf is valued by its state's V(s), as if the hidden state were known from there
on. The mean of V over b0 is what the planner would believe with no tree; the difference to
the best known value (SARSOP's) is the optimism that one second of search must remove.

    .venv/bin/python benchmarks/leaf_optimism.py [--particles 4000] [--domains ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import quality as Q

#: best known values (SARSOP, as commonly quoted; see ``quality.PUBLISHED``)
BEST = {"rocksample_7_8": 21.39, "rocksample_11_11": 21.56, "tag": -6.03}
#: table sizes that hold the whole reachable state space
MAX_STATES = {"rocksample_11_11": 262144}


def mean_leaf_value(
    domain: str, particles: int, workdir: str, seed: int = 7
) -> tuple[float, float, int]:
    """(mean, standard error, particles in the table) of V(s) over ``particles`` draws of b0."""
    from rospomdp.belief import ParticleBelief
    from rospomdp.compile.rng import seed_stream
    from rospomdp.solvers import SolverConfig, make_planner

    m = Q.compiled_model(Q.model_folder(domain, 0, workdir, 100))
    b = ParticleBelief.from_initial(m, particles, seed_stream(seed))
    cfg = SolverConfig(sims_per_move=1, mdp_max_states=MAX_STATES.get(domain, 1 << 15))
    p = make_planner("pomcp", m, cfg)
    p.plan(b)  # builds the table from the belief's reachable states
    if p.mdp is None:
        raise SystemExit(f"{domain}: no MDP table (more than {cfg.mdp_max_states} states)")
    vs = [p.mdp.value(s, p.depth) for s in b.particles]
    v = np.array([x for x in vs if x is not None])
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))), len(v)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domains", nargs="+", default=list(BEST), choices=list(BEST))
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--workdir", default="/tmp/rospomdp-leaf-optimism")
    ns = ap.parse_args(argv)
    print(f"{'domain':<20} {'mean V(s) over b0':>20} {'best known':>11} {'optimism':>9}")
    for d in ns.domains:
        mean, se, n = mean_leaf_value(d, ns.particles, ns.workdir)
        print(f"{d:<20} {mean:>12.2f} ± {se:<5.2f} {BEST[d]:>11.2f} {mean - BEST[d]:>9.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
