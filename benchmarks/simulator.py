"""Generative-model speed on ARMadillo, side by side in one run.

Variants, each timed on the same (state, legal action) pairs from random legal walks:
* compiled, called from a numba loop through a ``types.FunctionType`` pointer (as the solver
  calls it) and directly (dispatcher argument, inlinable);
* a hand-written numba step for ARMadillo (the yardstick, lives only here; same state layout,
  same random draws in the same order, so its outcomes must equal the compiled model's);
* the reference interpreter (Python).
Every loop copies the pair's state into the step's input array first (the same copy for all
numba variants; its own cost is printed as ``copy only``). A second table chains ``s -> s'``
with uniformly random ground actions (mostly invalid: the cheap path).
Then the time to the first ``step`` in a fresh process: cold (empty cache) and warm.

Targets: compiled >= 5,000,000 samples/s on one core and >= 0.5 x the yardstick.

``--baseline-src DIR`` adds a side-by-side table: this benchmark run in fresh processes on this
checkout's sources and on the rospomdp sources under ``DIR`` (e.g. an export of main),
alternating, best of ``--ab-rounds`` each, with the ratio.

    .venv/bin/python benchmarks/simulator.py [--samples 4000000] [--no-startup]
    git archive main src | tar -x -C /tmp/main && \
        .venv/bin/python benchmarks/simulator.py --no-startup --baseline-src /tmp/main/src
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit, types

ROOT = Path(__file__).resolve().parents[1]
#: the rospomdp sources benchmarked (``--src DIR``; default this checkout's)
SRC = Path(sys.argv[sys.argv.index("--src") + 1]).resolve() if "--src" in sys.argv else ROOT / "src"
sys.path.insert(0, str(SRC))

from rospomdp.compile import compile_model  # noqa: E402
from rospomdp.compile.api import RNG, STATE, STEP_FT  # noqa: E402
from rospomdp.compile.rng import rand01, seed_stream  # noqa: E402
from rospomdp.model import interpreter as interp  # noqa: E402

EXAMPLE = ROOT / "examples" / "armadillo"
TARGET = 5_000_000
STATES = types.Array(types.int64, 2, "C")
WALL: dict[int, float] = {}  # wall-clock rates, in measurement order (printed for reference)
IDX = types.Array(types.int64, 1, "C")


# ---- loops ------------------------------------------------------------------------------------
@njit(types.float64(STEP_FT, STATES, IDX, types.int64, STATE, STATE, RNG), cache=True)
def loop_fp(step_fn, S, A, n, s, out, rng):  # pragma: no cover - compiled
    acc = 0.0
    k = A.shape[0]
    m = S.shape[1]
    for i in range(n):
        j = i % k
        for q in range(m):
            s[q] = S[j, q]
        obs, r, done = step_fn(s, A[j], out, rng)
        acc += r + obs + done
    return acc


@njit
def loop_direct(step_fn, S, A, n, s, out, rng):  # pragma: no cover - compiled
    acc = 0.0
    k = A.shape[0]
    m = S.shape[1]
    for i in range(n):
        j = i % k
        for q in range(m):
            s[q] = S[j, q]
        obs, r, done = step_fn(s, A[j], out, rng)
        acc += r + obs + done
    return acc


@njit
def loop_copy(S, A, n, s, out, rng):  # pragma: no cover - compiled
    acc = 0.0
    k = A.shape[0]
    m = S.shape[1]
    for i in range(n):
        j = i % k
        for q in range(m):
            s[q] = S[j, q]
        acc += s[j % m] + A[j]
    return acc


@njit(types.float64(STEP_FT, types.int64, types.int64, STATE, STATE, RNG), cache=True)
def chain_fp(step_fn, n_actions, n, s, out, rng):  # pragma: no cover - compiled
    acc = 0.0
    s0 = s.copy()
    for _ in range(n):
        a = np.int64(rand01(rng) * n_actions)
        obs, r, done = step_fn(s, a, out, rng)
        acc += r + obs
        s, out = out, s
        if done:
            s[:] = s0
    return acc


@njit
def chain_direct(step_fn, n_actions, n, s, out, rng):  # pragma: no cover - compiled
    acc = 0.0
    s0 = s.copy()
    for _ in range(n):
        a = np.int64(rand01(rng) * n_actions)
        obs, r, done = step_fn(s, a, out, rng)
        acc += r + obs
        s, out = out, s
        if done:
            s[:] = s0
    return acc


# ---- the yardstick: ARMadillo written by hand -------------------------------------------------
# layout (checked against the model in ``yardstick_tables``)
N_LOC, N_OBJ = 8, 5
AT, POSS, NEAR, HAND, DOOR, PICKABLE, HOLD = 0, 40, 80, 88, 89, 97, 102
CAN, AUDITORIUM, NEAR_ELEV = 0, 2, 4


def yardstick_tables(cm):
    """Per ground action: kind (0 pick, 1 place, 2 push, 3 nav, 4 sense), args, and the
    constant parts of the precondition (connected / is_elevator / button) folded by hand."""
    m, g = cm.model, cm.model.grounding
    base = g.state.base
    assert (
        base["object_at"],
        base["possible_location"],
        base["near"],
        base["hand_empty"],
        base["door_is_open"],
        base["pickable"],
        base["holding"],
    ) == (AT, POSS, NEAR, HAND, DOOR, PICKABLE, HOLD), base
    kinds = {
        "pick_unknown": 0,
        "place_unknown": 1,
        "push_button": 2,
        "robot_navigation": 3,
        "sense_object": 4,
    }
    locs = m.types["discrete_location"].objects
    assert (m.types["obj"].objects[CAN], locs[AUDITORIUM], locs[NEAR_ELEV]) == (
        "can",
        "auditorium",
        "near_elevator1",
    )
    kind = np.array([kinds[a.schema] for a in g.actions], dtype=np.int64)
    args = np.zeros((len(g.actions), 4), dtype=np.int64)
    elev_dest = np.zeros(len(g.actions), dtype=np.int64)  # nav into an elevator: needs door
    for i, a in enumerate(g.actions):
        args[i, : len(a.args)] = a.args
        if a.schema == "robot_navigation":
            elev_dest[i] = int(m.nonfluent_values.get(("is_elevator", (a.args[2],)), False))
    return kind, args, elev_dest


def make_arm_step(KIND, ARGS, ELEV):
    """The hand-written step; the tables are closure constants (frozen into the code, like
    the generated module's globals) and, like the generated code, it is compiled without
    reference counting (``_nrt=False``: no atomic incref/decref of ``out``/``rng``)."""

    @njit(_nrt=False)
    def arm_step(s, a, out, rng):  # pragma: no cover - compiled
        for i in range(107):
            out[i] = s[i]
        k = KIND[a]
        r0 = ARGS[a, 0]
        if k == 3:  # robot_navigation(r, l1, l2)
            l1 = ARGS[a, 1]
            l2 = ARGS[a, 2]
            if s[NEAR + r0 * N_LOC + l1] == 0 or (ELEV[a] != 0 and s[DOOR + l1] == 0):
                return -1, -3400.0, False
            ok = rand01(rng) < 0.93
            if ok:
                out[NEAR + r0 * N_LOC + l1] = 0
                out[NEAR + r0 * N_LOC + l2] = 1
            obs = 1 if ok else 0
            rew = -120.0
        elif k == 4:  # sense_object(r, o, l)
            o = ARGS[a, 1]
            loc = ARGS[a, 2]
            if (
                s[NEAR + r0 * N_LOC + loc] == 0
                or s[POSS + o * N_LOC + loc] == 0
                or s[PICKABLE + o] == 0
            ):
                return -1, -3400.0, False
            if not rand01(rng) < 0.99:
                obs = 0
            elif s[AT + o * N_LOC + loc] != 0:
                obs = 2 if rand01(rng) < 0.8 else 1
            else:
                obs = 2 if rand01(rng) < 0.2 else 1
            rew = -120.0
        elif k == 0:  # pick_unknown(r, o, l)
            o = ARGS[a, 1]
            loc = ARGS[a, 2]
            if (
                s[HAND + r0] == 0
                or s[AT + o * N_LOC + loc] == 0
                or s[NEAR + r0 * N_LOC + loc] == 0
                or s[PICKABLE + o] == 0
            ):
                return -1, -3400.0, False
            ok = rand01(rng) < 0.93
            if ok:
                out[AT + o * N_LOC + loc] = 0
                out[HAND + r0] = 0
                out[HOLD + r0 * N_OBJ + o] = 1
            obs = 1 if ok else 0
            rew = -100.0
        elif k == 1:  # place_unknown(r, o1, o2, loc)
            o1 = ARGS[a, 1]
            o2 = ARGS[a, 2]
            loc = ARGS[a, 3]
            if (
                s[HOLD + r0 * N_OBJ + o1] == 0
                or s[AT + o2 * N_LOC + loc] == 0
                or s[NEAR + r0 * N_LOC + loc] == 0
            ):
                return -1, -3400.0, False
            ok = rand01(rng) < 0.93
            if ok:
                out[AT + o1 * N_LOC + loc] = 1
                out[HAND + r0] = 1
                out[HOLD + r0 * N_OBJ + o1] = 0
            obs = 1 if ok else 0
            rew = -100.0
        else:  # push_button(r, l, b): button association folded at grounding
            loc = ARGS[a, 1]
            if s[NEAR + r0 * N_LOC + loc] == 0 or s[HAND + r0] == 0:
                return -1, -3400.0, False
            ok = rand01(rng) < 0.93
            if ok:
                out[DOOR + loc] = 1
            obs = 1 if ok else 0
            rew = -160.0
        done = out[AT + CAN * N_LOC + AUDITORIUM] != 0 and out[NEAR + NEAR_ELEV] != 0
        if done:
            rew += 1400.0
        return obs, rew, done

    return arm_step


@njit
def loop_yard(arm_step, S, A, n, s, out, rng):  # pragma: no cover - compiled
    acc = 0.0
    k = A.shape[0]
    m = S.shape[1]
    for i in range(n):
        j = i % k
        for q in range(m):
            s[q] = S[j, q]
        obs, r, done = arm_step(s, A[j], out, rng)
        acc += r + obs + done
    return acc


@njit
def chain_yard(arm_step, n_actions, n, s, out, rng):  # pragma: no cover - compiled
    acc = 0.0
    s0 = s.copy()
    for _ in range(n):
        a = np.int64(rand01(rng) * n_actions)
        obs, r, done = arm_step(s, a, out, rng)
        acc += r + obs
        s, out = out, s
        if done:
            s[:] = s0
    return acc


# ---- driver -----------------------------------------------------------------------------------
def reachable_pairs(cm, n_walks: int, depth: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(state, legal action) pairs along random legal walks of the compiled model."""
    rng = np.random.default_rng(seed)
    stream = seed_stream(seed)
    S, A = [], []
    s, out = cm.new_state(), cm.new_state()
    for _ in range(n_walks):
        cm.init(s, stream)
        for _ in range(depth):
            legal = [a for a in range(cm.n_actions) if cm.legal(s, a)]
            a = legal[int(rng.integers(len(legal)))]
            S.append(s.copy())
            A.append(a)
            _, _, done = cm.step(s, a, out, stream)
            s, out = out, s
            if done:
                break
    return np.array(S, dtype=np.int64), np.array(A, dtype=np.int64)


def best_rate(fn, n: int, repeats: int = 3) -> float:
    """Samples per second of this process's CPU time, best of ``repeats`` (the box is shared
    by several busy processes, so wall-clock time would mostly measure the others)."""
    best, best_wall = float("inf"), float("inf")
    for _ in range(repeats):
        t, w = time.process_time(), time.perf_counter()
        fn(n)
        best = min(best, time.process_time() - t)
        best_wall = min(best_wall, time.perf_counter() - w)
    WALL[len(WALL)] = n / best_wall
    return n / best


def check_yardstick(cm, S, A, arm_step) -> None:
    """The yardstick draws the same numbers in the same order: outcomes must be identical."""
    for j in range(len(A)):
        for a in (int(A[j]), (int(A[j]) * 31 + 7) % cm.n_actions):
            o1, o2 = cm.new_state(), cm.new_state()
            x = cm.step(S[j], a, o1, seed_stream(j))
            y = arm_step(S[j], a, o2, seed_stream(j))
            assert (int(x[0]), float(x[1]), bool(x[2])) == (int(y[0]), float(y[1]), bool(y[2]))
            assert (o1 == o2).all(), cm.action_names[a]


STARTUP = r"""
import json, sys, time
t0 = time.perf_counter()
c0 = time.process_time()
from rospomdp.io.plp import read_plp_folder
from rospomdp.compile import compile_model
from rospomdp.compile.rng import seed_stream
t1 = time.perf_counter()
m = read_plp_folder(sys.argv[1])
t2 = time.perf_counter()
cm = compile_model(m, cache_dir=sys.argv[2])
s = cm.new_state(); rng = seed_stream(0); cm.init(s, rng)
cm.step(s, 0, cm.new_state(), rng)
t3 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "read": t2 - t1, "compile+first step": t3 - t2,
                  "total": t3 - t0, "cpu": time.process_time() - c0,
                  "generated": cm.generated, "cache_hits": cm.cache_hits}))
"""


def startup() -> list[tuple[str, dict]]:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    out = []
    with tempfile.TemporaryDirectory() as d:
        for label in ("cold", "warm"):
            res = subprocess.run(
                [sys.executable, "-c", STARTUP, str(EXAMPLE), d],
                env=env,
                capture_output=True,
                text=True,
                timeout=600,
                check=True,
            )
            out.append((label, json.loads(res.stdout.strip().splitlines()[-1])))
    return out


def side_by_side(baseline: Path, samples: int, rounds: int) -> None:
    """This benchmark in fresh processes on this checkout's sources and on ``baseline``,
    alternating; best of ``rounds`` each (CPU-time rates)."""
    trees = {"this": ROOT / "src", "baseline": baseline}
    best: dict[str, dict[str, float]] = {k: {} for k in trees}
    for _ in range(rounds):
        for label, src in trees.items():
            res = subprocess.run(
                [sys.executable, __file__, "--src", str(src), "--json", "--samples", str(samples)],
                capture_output=True,
                text=True,
                timeout=900,
                check=True,
            )
            got = json.loads(res.stdout.strip().splitlines()[-1])
            for table, rows in got.items():
                for name, rate in rows.items():
                    key = f"{table}: {name}"
                    best[label][key] = max(best[label].get(key, 0.0), rate)
    print(f"\nside by side, fresh processes, best of {rounds} (samples/s, CPU time):")
    print(f"{'variant':46s} {'this':>14s} {'baseline':>14s} {'ratio':>7s}")
    for key, rate in best["this"].items():
        if "interpreter" in key or "copy only" in key:
            continue
        base = best["baseline"][key]
        print(f"{key:46s} {rate:14,.0f} {base:14,.0f} {rate / base:7.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=4_000_000)
    ap.add_argument("--interp-samples", type=int, default=1500)
    ap.add_argument("--no-startup", action="store_true")
    ap.add_argument("--src", type=Path, default=ROOT / "src", help="rospomdp sources to time")
    ap.add_argument("--baseline-src", type=Path, help="also time these sources, side by side")
    ap.add_argument("--ab-rounds", type=int, default=2)
    ap.add_argument("--json", action="store_true", help="print only the rates, as JSON")
    args = ap.parse_args()

    from rospomdp.io.plp import read_plp_folder

    model = read_plp_folder(EXAMPLE)
    cm = compile_model(model)
    S, A = reachable_pairs(cm, n_walks=40, depth=15, seed=1)
    arm_step = make_arm_step(*yardstick_tables(cm))
    check_yardstick(cm, S, A, arm_step)
    s, out, rng = cm.new_state(), cm.new_state(), seed_stream(3)
    n = args.samples
    # warm up every loop once (compiles the uncached ones)
    for f in (
        lambda k: loop_fp(cm.step, S, A, k, s, out, rng),
        lambda k: loop_direct(cm.step, S, A, k, s, out, rng),
        lambda k: loop_copy(S, A, k, s, out, rng),
        lambda k: loop_yard(arm_step, S, A, k, s, out, rng),
        lambda k: chain_fp(cm.step, cm.n_actions, k, S[0].copy(), out, rng),
        lambda k: chain_direct(cm.step, cm.n_actions, k, S[0].copy(), out, rng),
        lambda k: chain_yard(arm_step, cm.n_actions, k, S[0].copy(), out, rng),
    ):
        f(1000)

    rates = {
        "compiled, function pointer": best_rate(
            lambda k: loop_fp(cm.step, S, A, k, s, out, rng), n
        ),
        "compiled, direct": best_rate(lambda k: loop_direct(cm.step, S, A, k, s, out, rng), n),
        "hand-written yardstick": best_rate(lambda k: loop_yard(arm_step, S, A, k, s, out, rng), n),
        "copy only (loop overhead)": best_rate(lambda k: loop_copy(S, A, k, s, out, rng), n),
    }

    def interp_run(k: int) -> None:
        g = np.random.default_rng(0)
        acts = model.grounding.actions
        dicts = [interp.array_to_state(model, S[j]) for j in range(min(k, len(A)))]
        for i in range(k):
            j = i % len(dicts)
            interp.step(model, dicts[j], acts[int(A[j])], g)

    rates["reference interpreter"] = best_rate(interp_run, args.interp_samples, repeats=1)
    chain = {
        "compiled, function pointer": best_rate(
            lambda k: chain_fp(cm.step, cm.n_actions, k, S[0].copy(), out, rng), n
        ),
        "compiled, direct": best_rate(
            lambda k: chain_direct(cm.step, cm.n_actions, k, S[0].copy(), out, rng), n
        ),
        "hand-written yardstick": best_rate(
            lambda k: chain_yard(arm_step, cm.n_actions, k, S[0].copy(), out, rng), n
        ),
    }

    if args.json:
        print(json.dumps({"pairs": rates, "chained": chain}))
        return
    yard = rates["hand-written yardstick"]
    interp_rate = rates["reference interpreter"]
    print(
        f"ARMadillo: {cm.state_size} state ints, {cm.n_actions} ground actions, "
        f"{len(A)} reachable (state, legal action) pairs; best of 3, CPU time, one core"
    )
    print(
        f"{'variant':30s} {'samples/s':>14s} {'ns/sample':>10s} {'x yardstick':>12s} "
        f"{'x interpreter':>14s} {'wall samples/s':>15s}"
    )
    for k, (name, r) in enumerate(rates.items()):
        print(
            f"{name:30s} {r:14,.0f} {1e9 / r:10.1f} {r / yard:12.2f} {r / interp_rate:14,.0f}"
            f" {WALL[k]:15,.0f}"
        )
    print(
        "\nchained s -> s' with uniformly random ground actions "
        f"({np.mean([not cm.legal(S[0], a) for a in range(cm.n_actions)]):.0%} invalid at the "
        "start state):"
    )
    ychain = chain["hand-written yardstick"]
    for k, (name, r) in enumerate(chain.items()):
        print(
            f"{name:30s} {r:14,.0f} {1e9 / r:10.1f} {r / ychain:12.2f} {'':14s}"
            f" {WALL[len(rates) + k]:15,.0f}"
        )
    print(
        f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: samples/s use "
        "this process's CPU time; wall-clock rates are shown for reference)"
    )
    fp = rates["compiled, function pointer"]
    print(
        f"\ntargets: compiled (function pointer) >= {TARGET:,}/s: "
        f"{'MET' if fp >= TARGET else 'MISSED'} ({fp:,.0f}); >= 0.5 x yardstick: "
        f"{'MET' if fp >= 0.5 * yard else 'MISSED'} ({fp / yard:.2f})"
    )
    print("(paper, for context: 82,844 samples/s generated Java simulator, 957/s rddlsim)")
    if args.baseline_src:
        side_by_side(args.baseline_src.resolve(), args.samples, args.ab_rounds)
    if not args.no_startup:
        print("\ntime to the first step in a fresh process (s):")
        for label, d in startup():
            print(
                f"  {label}: total {d['total']:.2f} = imports {d['imports']:.2f} + read "
                f"{d['read']:.2f} + compile/load + first step {d['compile+first step']:.2f}"
                f"; CPU {d['cpu']:.2f}  (generated={d['generated']}, "
                f"numba cache hits={d['cache_hits']})"
            )


if __name__ == "__main__":
    main()
