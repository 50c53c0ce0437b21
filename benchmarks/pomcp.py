"""POMCP speed on a real model (default: the ARMadillo task), printed side by side.

* simulations per second from the initial belief (80 particles, fresh tree, one core), for a
  fixed number of simulations and for the 1 s budget the CLI uses;
* time to the first decision in a new process, split into imports, model load, compile,
  plan: cold is a model never seen before (an empty model cache; the planners' kernels as
  ``scripts/setup.sh`` left them, compiled), warm the same model in a second process.

Targets: >= 100,000 simulations/s on ARMadillo; first decision <= 5 s cold and <= 1.5 s warm,
whole process.

``--baseline SRC`` also measures another revision's POMCP in the same run: ``SRC`` is the
``src`` folder of a checkout of it (e.g. ``git archive main src | tar -x -C /tmp/base``, then
``--baseline /tmp/base/src``); both run in alternating child processes, and the table prints
CPU-second rates side by side with their ratio. Another revision's first decisions are this
file run with ``PYTHONPATH`` set to its ``src`` (measured the same way; a tree without the
command line's ``exit_process`` ends its children with the interpreter's normal exit).

    .venv/bin/python benchmarks/pomcp.py [--model examples/armadillo] [--sims 200000]
        [--baseline SRC] [--no-first-decision | --first-decision-only]
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

T_START = time.perf_counter()
ROOT = Path(__file__).resolve().parents[1]
TARGET_SIMS = 100_000
TARGET_COLD = 5.0
TARGET_WARM = 1.5


def first_decision(model_path: str, sims: int) -> dict[str, float]:
    """Everything a fresh `rospomdp run` does before its first action, timed by phase."""
    t0 = time.perf_counter()
    from rospomdp.belief import ParticleBelief
    from rospomdp.compile import compile_model
    from rospomdp.compile.rng import seed_stream
    from rospomdp.io.loader import load_model
    from rospomdp.solvers import SolverConfig, make_planner

    t1 = time.perf_counter()
    model = load_model(model_path)
    t2 = time.perf_counter()
    compiled = compile_model(model)
    t3 = time.perf_counter()
    belief = ParticleBelief.from_initial(compiled, 80, seed_stream(0))
    planner = make_planner("pomcp", compiled, SolverConfig(seed=0))
    a, info = planner.plan(belief, sims)
    t4 = time.perf_counter()
    return {
        "imports": t1 - t0,
        "load_model": t2 - t1,
        "compile_model": t3 - t2,
        "belief_and_plan": t4 - t3,
        "plan_search": info.wall_time,
        "total": t4 - T_START,
        "cpu": time.process_time(),  # the whole process's CPU time so far
        "action": info.action_name,
    }


def child_run(model_path: str, env: dict[str, str], sims: int) -> dict[str, float]:
    t0 = time.perf_counter()
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(
        [sys.executable, __file__, "--child", "--model", model_path, "--child-sims", str(sims)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"child process failed:\n{out.stderr[-3000:]}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["process_wall"] = wall
    # user + sys of the whole child, its start and exit included
    res["process_cpu"] = ru1.ru_utime - ru0.ru_utime + ru1.ru_stime - ru0.ru_stime
    return res


def sims_per_second(model_path: str, sims: int, repeats: int) -> tuple[list[float], dict]:
    from rospomdp.belief import ParticleBelief
    from rospomdp.compile import compile_model
    from rospomdp.compile.rng import seed_stream
    from rospomdp.io.loader import load_model
    from rospomdp.solvers import SolverConfig, make_planner

    compiled = compile_model(load_model(model_path))
    belief = ParticleBelief.from_initial(compiled, 80, seed_stream(0))
    planner = make_planner("pomcp", compiled, SolverConfig(seed=0))
    planner.plan(belief, 1000)  # load the kernel, fill the legal-action cache
    rates, cpu_rates = [], []
    for _ in range(repeats):
        planner.reset()
        c0 = time.process_time()
        _, info = planner.plan(belief, sims)
        cpu = time.process_time() - c0
        rates.append(info.simulations / info.wall_time)
        cpu_rates.append(info.simulations / cpu)
    planner.reset()
    _, timed = planner.plan(belief, 1.0)
    meta = {
        "actions": compiled.n_actions,
        "state_size": compiled.state_size,
        "horizon": compiled.horizon,
        "tree_nodes": info.tree_nodes,
        "max_depth": info.max_depth,
        "timed_sims": timed.simulations,
        "timed_rate": timed.simulations / timed.wall_time,
        "best_action": timed.action_name,
        "cpu_rates": cpu_rates,
    }
    return rates, meta


def rate_child(model_path: str, sims: int) -> dict[str, float]:
    """Simulations per CPU second of one fresh search (in a child process)."""
    from rospomdp.belief import ParticleBelief
    from rospomdp.compile import compile_model
    from rospomdp.compile.rng import seed_stream
    from rospomdp.io.loader import load_model
    from rospomdp.solvers import SolverConfig, make_planner

    compiled = compile_model(load_model(model_path))
    belief = ParticleBelief.from_initial(compiled, 80, seed_stream(0))
    planner = make_planner("pomcp", compiled, SolverConfig(seed=0))
    planner.plan(belief, 1000)
    planner.reset()
    c0 = time.thread_time()
    _, info = planner.plan(belief, sims)
    return {"cpu_rate": info.simulations / (time.thread_time() - c0), "nodes": info.tree_nodes}


def compare(model_path: str, baseline: str, sims: int, rounds: int) -> None:
    """This checkout against ``baseline`` (a ``src`` folder), alternating child processes."""
    here = str(ROOT / "src")
    rates: dict[str, list[float]] = {"baseline": [], "this": []}
    nodes: dict[str, int] = {}
    for _ in range(rounds):
        for name, src in (("baseline", baseline), ("this", here)):
            env = dict(os.environ, PYTHONPATH=src, NUMBA_NUM_THREADS="1")
            out = subprocess.run(
                [sys.executable, __file__, "--rate-child", "--model", model_path,
                 "--sims", str(sims)],
                env=env, capture_output=True, text=True, timeout=900, check=False,
            )  # fmt: skip
            if out.returncode != 0:
                raise SystemExit(f"{name} child failed:\n{out.stderr[-3000:]}")
            res = json.loads(out.stdout.strip().splitlines()[-1])
            rates[name].append(res["cpu_rate"])
            nodes[name] = res["nodes"]
    print(f"POMCP per CPU second, {sims} simulations, {rounds} alternating rounds:")
    for name in ("baseline", "this"):
        r = rates[name]
        print(
            f"  {name:9} best {max(r):>10,.0f}   median {statistics.median(r):>10,.0f}   "
            f"tree {nodes[name]:,} nodes"
        )
    print(
        f"  this / baseline: best {max(rates['this']) / max(rates['baseline']):.3f}x   "
        f"median {statistics.median(rates['this']) / statistics.median(rates['baseline']):.3f}x"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", default=str(ROOT / "examples" / "armadillo"))
    ap.add_argument("--sims", type=int, default=200_000, help="simulations per timed search")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--child-sims", type=int, default=1000, help=argparse.SUPPRESS)
    ap.add_argument("--baseline", default=None, metavar="SRC", help="another revision's src")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds with --baseline")
    ap.add_argument("--no-first-decision", action="store_true", help="skip the cold/warm runs")
    ap.add_argument("--first-decision-only", action="store_true", help="only the cold/warm runs")
    ap.add_argument("--rate-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rate_child:
        print(json.dumps(rate_child(args.model, args.sims)))
        return
    if args.baseline:
        compare(args.model, args.baseline, args.sims, args.rounds)
    if args.child:
        print(json.dumps(first_decision(args.model, args.child_sims)))
        try:
            from rospomdp.cli.app import exit_process
        except ImportError:  # an older tree (PYTHONPATH of a checkout compared): a normal exit
            return
        exit_process(0)  # the end of every `rospomdp` command: no interpreter teardown

    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    load = os.getloadavg()[0]
    print(
        f"model: {args.model}  (load average {load:.2f} on {os.cpu_count()} cores: numbers "
        "are for a shared machine)"
    )
    if not args.first_decision_only:
        simulations_per_second(args)
    if args.no_first_decision:
        return
    first_decisions(args.model)


def simulations_per_second(args: argparse.Namespace) -> None:
    rates, meta = sims_per_second(args.model, args.sims, args.repeats)
    best, med = max(rates), statistics.median(rates)
    print(
        f"  {meta['actions']} ground actions, state of {meta['state_size']} slots, "
        f"horizon {meta['horizon']}"
    )
    print(f"POMCP, {args.sims} simulations from the initial belief (80 particles), one core:")
    print(
        f"  simulations/s   best {best:>10,.0f}   median {med:>10,.0f}   "
        f"target {TARGET_SIMS:,}   best/target {best / TARGET_SIMS:.2f}x"
    )
    cbest = max(meta["cpu_rates"])
    print(
        f"  per CPU second  best {cbest:>10,.0f}   median "
        f"{statistics.median(meta['cpu_rates']):>10,.0f}   target {TARGET_SIMS:,}   "
        f"best/target {cbest / TARGET_SIMS:.2f}x   (robust to a busy machine)"
    )
    print(f"  tree: {meta['tree_nodes']:,} nodes, max depth {meta['max_depth']}")
    print(
        f"  1 s budget: {meta['timed_sims']:,} simulations ({meta['timed_rate']:,.0f}/s), "
        f"chooses {meta['best_action']}"
    )


def first_decisions(model_path: str) -> None:
    # rospomdp's bytecode as set-up left it (its warm-up imported every module), whatever
    # PYTHONDONTWRITEBYTECODE says here: without it each child compiles ~50 modules (0.3 s)
    import rospomdp

    compileall.compile_dir(str(Path(rospomdp.__file__).parent), quiet=1)
    with tempfile.TemporaryDirectory(prefix="rospomdp-bench-") as tmp:
        env = dict(os.environ)
        env.pop("NUMBA_CACHE_DIR", None)  # the kernels' caches beside their sources
        env["ROSPOMDP_CACHE"] = str(Path(tmp) / "compiled")  # models: a never-seen one
        cold = child_run(model_path, env, 1000)
        warm = child_run(model_path, env, 1000)
    print("first decision in a new process (1000 simulations; phases in seconds):")
    print(
        f"  {'':8} {'process':>8} {'CPU':>8} {'decided':>8} {'imports':>8} {'load':>8} "
        f"{'compile':>8} {'plan':>8}"
    )
    for name, r in (("cold", cold), ("warm", warm)):
        print(
            f"  {name:8} {r['process_wall']:8.2f} {r['process_cpu']:8.2f} {r['total']:8.2f} "
            f"{r['imports']:8.2f} {r['load_model']:8.2f} {r['compile_model']:8.2f} "
            f"{r['belief_and_plan']:8.2f}"
        )
    print(
        "  (process: the whole child, wall and user+sys CPU; decided: wall at its first decision)"
    )
    for name, r, target in (("cold", cold, TARGET_COLD), ("warm", warm, TARGET_WARM)):
        print(
            f"  {name} {r['process_wall']:.2f} s wall, {r['process_cpu']:.2f} s CPU; target "
            f"{target:.1f} s: {r['process_wall'] / target:.2f}x wall, "
            f"{r['process_cpu'] / target:.2f}x CPU"
        )


if __name__ == "__main__":
    main()
