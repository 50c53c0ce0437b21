"""Model learning on ARMadillo: the paper's model planning in a world that differs from it.

True world ``examples/armadillo-true-world`` (sense accuracy 0.65, pick 0.75, navigation 0.85;
runtimes uniform/normal with known parameters) against the paper's model (0.8, 0.93, 0.93).
Each part is a subcommand that prints its table and writes its figures as JSON, so the parts
can run side by side in separate processes:

* ``estimate``: N episodes planned with the paper's model in the true world, then
  ``rospomdp learn``: old, new, truth, |error|, interval; refitted runtimes against the true
  ones; place attempts and successes counted straight from the logs. ``--keep DIR`` keeps the
  logs and the learned model.
* ``arm MODEL``: N episodes planned with MODEL in the true world (one side of a comparison).
* ``pair A.json B.json``: two arms on the same seeds: each one's success and mean discounted
  return, what each did per episode (sensings, invalid picks, ...), and the paired difference
  B - A with its standard error. Given the arms' log folders instead, it also prints the
  planner's belief before its first pick and the discounted return split by skill.
* ``coverage``: S independent sets of N episodes (a cheap belief-driven policy of the paper's
  model, ``ScriptedPolicy``: the criterion is about estimation), each learned on its own; how
  often each exercised parameter's 95 % interval covers the truth.
* ``online``: ``eval --learn-every K`` (``learn_while_acting``): the learning curve.

    .venv/bin/python benchmarks/learn_armadillo.py estimate --solver despot --sims 2500
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from rospomdp.execution.log import EpisodeLog
from rospomdp.execution.loop import Episode, EpisodeConfig
from rospomdp.execution.session import compile_path, evaluate
from rospomdp.execution.world import SimulatedWorld, WorldSpec, runtimes_of_model
from rospomdp.io.loader import load_model
from rospomdp.learn.api import LearnResult, learn, write_learned
from rospomdp.learn.online import learn_while_acting
from rospomdp.solvers.base import DespotConfig, PomcpConfig, SolverConfig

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
EDGES = (
    ("open_area", "near_elevator1"),
    ("open_area", "auditorium"),
    ("open_area", "corridor"),
    ("open_area", "corner_area"),
    ("corner_area", "outside_lab211"),
    ("lab211", "outside_lab211"),
    ("corner_area", "auditorium"),
    ("corner_area", "corridor"),
    ("corner_area", "near_elevator1"),
    ("near_elevator1", "corridor"),
    ("near_elevator1", "auditorium"),
    ("corridor", "auditorium"),
)
CAN_PLACES = ("corridor", "outside_lab211")


# ---- planning ------------------------------------------------------------------------------
def solver_config(args: argparse.Namespace) -> SolverConfig:
    return SolverConfig(
        sims_per_move=args.sims,
        time_per_move=None,
        max_depth=args.max_depth,
        pomcp=PomcpConfig(root_particles=args.root_particles),
        despot=DespotConfig(lam=args.despot_lam, scenarios=args.despot_scenarios),
    )


def run(model: Path, n: int, seed: int, args: argparse.Namespace, log_dir: Path | None) -> dict:
    """``n`` episodes planned with ``model`` in the true world, seeds ``seed..seed+n-1``."""
    res = evaluate(
        model,
        n,
        args.solver,
        solver_config(args),
        EpisodeConfig(seed=seed),
        world=WorldSpec(None, str(TRUE)),
        workers=args.workers,
        log_dir=str(log_dir) if log_dir else None,
    )
    return res.as_dict()


def place_counts(rows: list[dict]) -> dict[str, int]:
    """Place attempts and their outcomes, counted from the episodes' actions and observations."""
    out = {"attempts": 0, "success": 0, "failure": 0, "invalid": 0}
    for row in rows:
        for a, o in zip(row["actions"], row["observations"], strict=True):
            if a.startswith("place_unknown("):
                out["attempts"] += 1
                out[o if o in ("success", "invalid") else "failure"] += 1
    return out


# ---- reporting -----------------------------------------------------------------------------
def param_table(result: LearnResult) -> tuple[list[dict], float]:
    """Rows (with truth, error, cover) and the mean absolute error over exercised ones."""
    rows, errs = [], []
    print(f"{'parameter':<48} {'old':>6} {'new':>7} {'truth':>6} {'|err|':>6}  95% interval")
    for r in result.params:
        t = TRUTH[r["parameter"]]
        e = abs(r["new"] - t)
        lo, hi = r["ci95"]
        cover = lo <= t <= hi
        if r["exercised"]:
            errs.append(e)
        rows.append({**r, "truth": t, "abs_error": e, "covers": cover})
        print(
            f"{r['parameter']:<48} {r['old']:>6.3f} {r['new']:>7.4f} {t:>6.3f} {e:>6.4f}  "
            f"{lo:.3f}..{hi:.3f} {'covers' if cover else 'MISSES'}  n={r['events']:.0f}"
            + ("" if r["exercised"] else "  (not exercised)")
        )
    mae = float(np.mean(errs)) if errs else float("nan")
    print(f"mean absolute error over exercised parameters: {mae:.4f}")
    return rows, mae


def runtime_table(result: LearnResult) -> tuple[list[dict], float | None]:
    truth_rt = runtimes_of_model(load_model(TRUE))
    print(f"\n{'runtime parameter':<58} {'new':>8} {'truth':>8} {'rel err':>8}")
    rows, rel = [], []
    for r in result.runtimes:
        if r["note"]:
            continue
        plp, what, _fam, tag = r["parameter"].split(".")
        t = dict(truth_rt[(plp, what.replace("runtime_given_", ""))].params)[tag]
        e = abs(r["new"] - t) / max(abs(t), 1e-9)
        rel.append(e)
        rows.append({**r, "truth": t, "rel_error": e})
        print(f"{r['parameter']:<58} {r['new']:>8.3f} {t:>8.3f} {e:>8.3%}")
    return rows, (max(rel) if rel else None)


def summary(d: dict) -> str:
    r = d["discounted_return"]
    return f"success {d['success_rate']:.3f}  return {r['mean']:+.1f} ± {r['stderr']:.1f}"


# ---- subcommands ---------------------------------------------------------------------------
def cmd_estimate(args: argparse.Namespace) -> dict:
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="learn-armadillo-"))
    logs = work / "logs"
    d = run(PAPER, args.episodes, args.seed, args, logs)
    result = learn(PAPER, [logs], args.prior_strength)
    write_learned(result, work / "learned")
    print(
        f"{args.episodes} episodes, paper's model in the true world, {args.solver} "
        f"{args.sims} sims/move: {summary(d)}"
    )
    rows, mae = param_table(result)
    rt_rows, rt_max = runtime_table(result)
    places = place_counts(d["per_episode"])
    print(f"\nplace_unknown in the logs: {places}")
    return {
        "episodes_used": len(result.episodes),
        "skipped": [str(p) for p in result.problems],
        "run": {k: d[k] for k in ("success_rate", "discounted_return")},
        "params": rows,
        "mae": mae,
        "runtimes": rt_rows,
        "runtime_max_rel_err": rt_max,
        "place_counts": places,
        "learned_model": str(work / "learned"),
    }


def cmd_arm(args: argparse.Namespace) -> dict:
    d = run(Path(args.model), args.episodes, args.seed, args, args.log_dir)
    print(f"{args.model}: {args.episodes} episodes in the true world: {summary(d)}")
    print(f"place_unknown: {place_counts(d['per_episode'])}")
    return {"model": args.model, **d, "place_counts": place_counts(d["per_episode"])}


def arm_rows(path: Path) -> dict[int, dict]:
    """``seed -> {discounted_return, reached_goal, ...}`` of an ``arm --json`` file, or of a
    folder of episode logs (the finished episodes of an arm that is still running)."""
    if path.is_dir():
        out = {}
        for f in sorted(path.glob("episode-*.jsonl")):
            recs = [json.loads(line) for line in f.read_text().splitlines() if line.strip()]
            if recs and recs[-1].get("type") == "end":
                steps = [r for r in recs if r.get("type") == "step"]
                out[int(f.stem.split("-")[1])] = {
                    **recs[-1],
                    "actions": [r["action"] for r in steps],
                    "observations": [r["observation"] for r in steps],
                    "rewards": [r["reward"] for r in steps],
                    "beliefs": [r.get("belief", {}) for r in steps],
                }
        return out
    return {e["seed"]: e for e in json.loads(path.read_text())["per_episode"]}


BEHAVIOUR = ("steps", "senses", "senses_1st_pick", "invalid_picks", "pick_fails", "nav_fails")


def behaviour(row: dict) -> dict[str, int]:
    """What one episode did: steps, sensings (all, and before its first pick), invalid picks
    (the can was not there: -3400 each), failed picks and failed navigations."""
    out = dict.fromkeys(BEHAVIOUR, 0)
    picked = False
    for a, o in zip(row["actions"], row["observations"], strict=True):
        out["steps"] += 1
        if a.startswith("sense_object("):
            out["senses"] += 1
            out["senses_1st_pick"] += not picked
        elif a.startswith("pick_unknown("):
            picked = True
            out["invalid_picks"] += o == "invalid"
            out["pick_fails"] += o == "failure"
        elif a.startswith("robot_navigation("):
            out["nav_fails"] += o == "failure"
    return out


def reward_parts(row: dict, discount: float) -> dict[str, float]:
    """One episode's discounted return split by what earned it: each skill (picks and
    placements also by outcome; the goal reward comes with the last navigation)."""
    out: dict[str, float] = {}
    for t, (a, o, r) in enumerate(
        zip(row["actions"], row["observations"], row["rewards"], strict=True)
    ):
        kind = a[: a.index("(")]
        if kind in ("pick_unknown", "place_unknown"):
            kind = f"{kind} {o}"
        out[kind] = out.get(kind, 0.0) + discount**t * r
    return out


def first_pick(row: dict) -> tuple[float, bool] | None:
    """The planner's belief that the can is at the table of its first pick, just before
    that pick (the belief logged after the previous step), and whether the pick was invalid."""
    for t, (a, o) in enumerate(zip(row["actions"], row["observations"], strict=True)):
        if a.startswith("pick_unknown(") and t > 0:
            table = a[a.index("(") + 1 : -1].split(",")[2]
            return float(row["beliefs"][t - 1][f"object_at(can,{table})"]), o == "invalid"
    return None


def cmd_pair(args: argparse.Namespace) -> dict:
    a, b = arm_rows(Path(args.a)), arm_rows(Path(args.b))
    seeds = sorted(set(a) & set(b))
    for name, d in ((args.a, a), (args.b, b)):
        r = np.array([d[s]["discounted_return"] for s in seeds])
        ok = sum(bool(d[s]["reached_goal"]) for s in seeds)
        print(
            f"  {name}: success {ok}/{len(seeds)}  return {r.mean():+.1f} ± "
            f"{r.std(ddof=1) / math.sqrt(len(r)):.1f}"
        )
    print(f"  per episode (mean over the {len(seeds)} shared seeds):")
    print(f"    {'':<10}" + "".join(f"{k:>16}" for k in BEHAVIOUR))
    for tag, d in (("A", a), ("B", b)):
        rows = [behaviour(d[s]) for s in seeds]
        means = [np.mean([r[k] for r in rows]) for k in BEHAVIOUR]
        print(f"    {tag:<10}" + "".join(f"{m:>16.2f}" for m in means))
    if all("rewards" in d[s] for d in (a, b) for s in seeds):  # log folders: split the return
        gamma = load_model(TRUE).discount
        pa = [reward_parts(a[s], gamma) for s in seeds]
        pb = [reward_parts(b[s], gamma) for s in seeds]
        for tag, d in (("A", a), ("B", b)):
            picks = [p for p in (first_pick(d[s]) for s in seeds) if p is not None]
            held = np.mean([p[0] for p in picks])
            wrong = np.mean([p[1] for p in picks])
            print(
                f"  {tag}: belief in the table before the first pick {held:.3f} (mean of "
                f"{len(picks)}); that pick invalid in {wrong:.3f}"
            )
        print(f"  discounted return by source, mean per episode (discount {gamma}):")
        for kind in sorted({k for p in pa + pb for k in p}):
            ra = np.array([p.get(kind, 0.0) for p in pa])
            rb = np.array([p.get(kind, 0.0) for p in pb])
            dd = rb - ra
            print(
                f"    {kind:<24} A {ra.mean():>8.1f}  B {rb.mean():>8.1f}  B - A "
                f"{dd.mean():>+7.1f} ± {dd.std(ddof=1) / math.sqrt(len(dd)):.1f}"
            )
    diff = np.array([b[s]["discounted_return"] - a[s]["discounted_return"] for s in seeds])
    se = float(diff.std(ddof=1) / math.sqrt(len(diff)))
    print(
        f"  B - A over {len(seeds)} shared seeds: {diff.mean():+.1f} ± {se:.1f} (s.e.), "
        f"{diff.mean() / se:.2f} s.e.; B better on {int((diff > 0).sum())}, "
        f"worse on {int((diff < 0).sum())}, equal on {int((diff == 0).sum())}"
    )
    return {
        "a": args.a,
        "b": args.b,
        "seeds": seeds,
        "mean": float(diff.mean()),
        "stderr": se,
        "per_seed": {s: float(d) for s, d in zip(seeds, diff, strict=True)},
    }


class _Info:
    def to_dict(self, top: int | None = 5) -> dict[str, Any]:
        return {}


class ScriptedPolicy:
    """A cheap policy that acts on the paper model's belief (what the loop filters from the
    observations): look at a table until one location is likely enough (a threshold drawn
    per episode), pick there, carry the can to the auditorium, place it, go to the elevator.
    Where the robot is, whether it holds or has placed the can and which table an invalid
    pick ruled out it reads from its own observations, so a re-seeded (depleted) particle
    belief cannot send it round in circles. It sees only what a planner sees, so learning
    from its logs is as valid as from a planner's."""

    def __init__(self, compiled: Any, seed: int):
        m = compiled.model
        g = m.grounding
        self.compiled = compiled
        self.key = {g.key_name(m, k): i for i, k in enumerate(g.state.keys)}
        self.act = {n: i for i, n in enumerate(compiled.action_names)}
        self.rng = np.random.default_rng([seed, 0x5C])
        self.threshold = float(self.rng.uniform(0.7, 0.97))
        self.adj: dict[str, list[str]] = {}
        for x, y in EDGES:
            self.adj.setdefault(x, []).append(y)
            self.adj.setdefault(y, []).append(x)
        self.here = "near_elevator1"
        self.holding = self.placed = False
        self.ruled_out: set[str] = set()

    def _go(self, there: str) -> int:
        prev = {self.here: self.here}
        queue = deque([self.here])
        while queue:
            x = queue.popleft()
            for y in self.adj[x]:
                if y not in prev:
                    prev[y] = x
                    queue.append(y)
        step = there
        while prev[step] != self.here:
            step = prev[step]
        return self.act[f"robot_navigation(armadillo,{self.here},{step})"]

    def plan(self, belief: Any, budget: Any, depth: Any = None) -> tuple[int, _Info]:
        if self.placed:
            return self._go("near_elevator1"), _Info()
        if self.holding:
            if self.here == "auditorium":
                return self.act["place_unknown(armadillo,can,table3,auditorium)"], _Info()
            return self._go("auditorium"), _Info()
        marg = belief.marginals()
        p = {x: float(marg[self.key[f"object_at(can,{x})"]]) for x in CAN_PLACES}
        for x in self.ruled_out:
            p[x] = 0.0
        best = max(CAN_PLACES, key=lambda x: p[x])
        if p[best] >= self.threshold or self.ruled_out:
            if self.here == best:
                return self.act[f"pick_unknown(armadillo,can,{best})"], _Info()
            return self._go(best), _Info()
        look = self.here if self.here in CAN_PLACES else "corridor"
        if self.here == look:
            return self.act[f"sense_object(armadillo,can,{look})"], _Info()
        return self._go(look), _Info()

    def update(self, a: int, o: int) -> None:
        name = self.compiled.action_names[a]
        symbol = self.compiled.obs_symbol(a, o)
        args = name[name.index("(") + 1 : -1].split(",")
        if name.startswith("robot_navigation(") and symbol == "success":
            self.here = args[2]
        elif name.startswith("pick_unknown("):
            if symbol == "success":
                self.holding = True
            elif symbol == "invalid":
                self.ruled_out.add(args[2])
        elif name.startswith("place_unknown(") and symbol == "success":
            self.holding, self.placed = False, True

    def reset(self) -> None:
        pass


def scripted_episodes(compiled: Any, seeds: range, log_dir: Path) -> list[Path]:
    log_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed in seeds:
        world = SimulatedWorld(compiled, seed, WorldSpec(None, str(TRUE)))
        path = log_dir / f"episode-{seed}.jsonl"
        with EpisodeLog(path) as elog:
            ep = Episode(compiled, ScriptedPolicy(compiled, seed), world, EpisodeConfig(seed), elog)
            ep.run()
        paths.append(path)
    return paths


def cmd_coverage(args: argparse.Namespace) -> dict:
    compiled = compile_path(PAPER)
    work = Path(tempfile.mkdtemp(prefix="learn-coverage-"))
    print(f"episode logs in {work}/set-NN", flush=True)
    sets: list[dict] = []
    covered = total = 0
    for k in range(args.sets):
        seeds = range(args.seed + k * args.episodes, args.seed + (k + 1) * args.episodes)
        logs = scripted_episodes(compiled, seeds, work / f"set-{k:02d}")
        result = learn(PAPER, logs, args.prior_strength)
        row: dict[str, Any] = {"set": k, "seeds": [seeds[0], seeds[-1]], "params": {}}
        for r in result.params:
            if not r["exercised"]:
                continue
            t = TRUTH[r["parameter"]]
            lo, hi = r["ci95"]
            row["params"][r["parameter"]] = {
                "new": r["new"],
                "ci95": [lo, hi],
                "events": r["events"],
                "covers": lo <= t <= hi,
            }
            covered += lo <= t <= hi
            total += 1
        sets.append(row)
        misses = [n for n, v in row["params"].items() if not v["covers"]]
        print(f"set {k:>2} seeds {seeds[0]}..{seeds[-1]}: misses {misses or 'none'}", flush=True)
        if args.json:  # after every set, so a run stopped early keeps what it measured
            Path(args.json).write_text(json.dumps({"args": vars(args), "sets": sets}) + "\n")
    per = {}
    for name in TRUTH:
        hits = [s["params"][name]["covers"] for s in sets if name in s["params"]]
        if hits:
            per[name] = {"covers": int(sum(hits)), "sets": len(hits)}
            print(f"  {name:<48} covers in {sum(hits)}/{len(hits)}")
    print(f"all exercised parameters: {covered}/{total} intervals cover the truth")
    return {"sets": sets, "per_parameter": per, "covered": covered, "total": total}


def cmd_coverage_summary(args: argparse.Namespace) -> dict:
    """Sets of one or more ``coverage --json`` files (also of runs stopped early): how often
    each parameter's interval covers the truth, and its mean absolute error over the sets."""
    sets = [st for f in args.files for st in json.loads(Path(f).read_text())["sets"]]
    per: dict[str, dict] = {}
    for name, t in TRUTH.items():
        rows = [st["params"][name] for st in sets if name in st["params"]]
        if not rows:
            continue
        err = [abs(r["new"] - t) for r in rows]
        per[name] = {
            "covers": sum(r["covers"] for r in rows),
            "sets": len(rows),
            "mean_abs_error": float(np.mean(err)),
            "max_abs_error": float(np.max(err)),
            "mean_events": float(np.mean([r["events"] for r in rows])),
        }
    print(f"{len(sets)} sets; {'parameter':<46} {'covers':>8} {'mean|err|':>10} {'max|err|':>9}")
    for name, v in per.items():
        print(
            f"  {name:<54} {v['covers']:>3}/{v['sets']:<4} {v['mean_abs_error']:>10.4f} "
            f"{v['max_abs_error']:>9.4f}"
        )
    hit = sum(v["covers"] for v in per.values())
    total = sum(v["sets"] for v in per.values())
    print(f"all exercised parameters: {hit}/{total} intervals cover the truth")
    return {"sets": len(sets), "per_parameter": per, "covered": hit, "total": total}


def cmd_online(args: argparse.Namespace) -> dict:
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="learn-online-"))
    curve = learn_while_acting(
        PAPER,
        args.episodes,
        args.learn_every,
        args.solver,
        solver_config(args),
        EpisodeConfig(seed=args.seed),
        work,
        world=WorldSpec(None, str(TRUE)),
        workers=args.workers,
        prior_strength=args.prior_strength,
    )
    print(f"learning while acting, refit every {args.learn_every} episodes")
    for b in curve["blocks"]:
        print(f"  block {b['block']:>3} seeds {b['seeds']}  {summary(b)}")
    return curve


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)

    def common(sp: argparse.ArgumentParser, seed: int) -> None:
        sp.add_argument("--episodes", type=int, default=200)
        sp.add_argument("--seed", type=int, default=seed)
        sp.add_argument("--prior-strength", type=float, default=10.0)
        sp.add_argument("--json", default=None, help="write every figure to this file")

    def planner(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--solver", default="despot")
        sp.add_argument("--sims", type=int, default=2500)
        sp.add_argument("--root-particles", type=int, default=1000)
        sp.add_argument(
            "--max-depth", type=int, default=None, help="search depth (default: the horizon, 15)"
        )
        sp.add_argument(
            "--despot-lam", type=float, default=DespotConfig.lam, help="DESPOT's regularisation"
        )
        sp.add_argument(
            "--despot-scenarios", type=int, default=DespotConfig.scenarios, help="DESPOT's K"
        )
        sp.add_argument("--workers", type=int, default=1)

    e = sub.add_parser("estimate")
    common(e, 10_000)
    planner(e)
    e.add_argument("--keep", default=None, help="keep the logs and the learned model here")
    a = sub.add_parser("arm")
    a.add_argument("model")
    common(a, 110_000)
    planner(a)
    a.add_argument("--log-dir", type=Path, default=None, help="keep the episode logs here")
    pr = sub.add_parser("pair")
    pr.add_argument("a")
    pr.add_argument("b")
    pr.add_argument("--json", default=None)
    c = sub.add_parser("coverage")
    common(c, 300_000)
    c.add_argument("--sets", type=int, default=20)
    cs = sub.add_parser("coverage-summary")
    cs.add_argument("files", nargs="+")
    cs.add_argument("--json", default=None)
    o = sub.add_parser("online")
    common(o, 210_000)
    planner(o)
    o.add_argument("--learn-every", type=int, default=20)
    o.add_argument("--keep", default=None)
    args = p.parse_args()
    out = {
        "estimate": cmd_estimate,
        "arm": cmd_arm,
        "pair": cmd_pair,
        "coverage": cmd_coverage,
        "coverage-summary": cmd_coverage_summary,
        "online": cmd_online,
    }[args.cmd](args)
    if args.json:
        Path(args.json).write_text(
            json.dumps({"args": vars(args), **out}, indent=2, default=str) + "\n"
        )


if __name__ == "__main__":
    main()
