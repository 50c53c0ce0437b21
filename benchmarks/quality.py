"""Decision quality at a fixed thinking time: RockSample and Tag, side by side with pomdp_py.

For each domain this runs N seeded episodes: seeds S .. S + N - 1, each with a per-move
budget (default 1 s), spread over the machine's cores. It reports the mean discounted return
± standard error, the mean steps, and simulations per move and per second. rospomdp's
episodes are one sweep (``rospomdp.execution.sweep``: models = the domains, the planner,
the flags' settings, the seeds) on the local backend or Ray (``--backend ray [--address
ADDR]``), so every episode is a row of one results table, written as it finishes; the table
printed here is computed from that table and the episodes' logs. Running again with the same
``--output DIR`` (or ``--workdir``) and flags resumes: finished episodes are not run again.
Every episode goes through rospomdp's own loop: read the RDDL, compile, plan with the chosen
planner on a particle belief, act in a simulated world.
On RockSample(7, 8) it then runs pomdp_py's POMCP on pomdp_py's own RockSample example. The
budget is the same, and so are the seeds and true rock qualities. It runs in the separate venv
of ``benchmarks/pomdp_py_env.sh``. Both returns and the ratio of simulations per second are
printed in the same run.

    .venv/bin/python benchmarks/quality.py --domain rocksample_7_8 --episodes 100
    .venv/bin/python benchmarks/quality.py --domain tag --episodes 200 --time 1.0
    .venv/bin/python benchmarks/quality.py --domain all --episodes 4 --time 0.2   # smoke run
    .venv/bin/python benchmarks/quality.py --help        # every planner config field as a flag
    .venv/bin/python benchmarks/quality.py --merge a.json b.json   # one table from chunked runs
    nice -n 15 .venv/bin/python benchmarks/quality.py --domain rocksample_7_8 tag --episodes 4 \
        --sims 2000 --time 0 --pomdp-py-episodes 0 --output /tmp/q-sweep --backend ray

Long runs can be split into chunks of seeds (``--seed 0 --episodes 25``, ``--seed 25 ...``),
each with its own ``--json``; ``--merge`` checks that the chunks ran the same settings on
distinct seeds and prints the table of them all.

Planner settings: ``--planner pomcp`` (default), ``--planner despot`` or both
(``--planner pomcp despot``: one sweep, one table); every ``SolverConfig`` field is a flag, ``--solver-<field>``, e.g. ``--solver-ucb-c 10
--solver-rollout random``, and every ``DespotConfig`` field ``--despot-<field>``, e.g.
``--planner despot --despot-scenarios 500``; DESPOT's rows are named ``rospomdp-despot``.
The episode settings are ``--time``/``--sims``,
``--particles`` and ``--horizon``.
Results go to stdout. Progress goes to stderr. ``--json FILE`` writes every episode and the
summary rows. The sweep folder (``--output``, default ``--workdir``/sweep) holds
results.csv / results.json, the episode logs (rospomdp's JSON lines) under logs/ and, with
``--output``, report.html.
In the table, "ended" counts the episodes that reached a terminal state (RockSample: exited
east; Tag: tagged) before the step cap. "lost" counts the episodes whose belief could not
explain an observation. For rospomdp that means the loop re-seeded the belief from the prior;
for pomdp_py it means no particle could be refilled.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
import time
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from quality_lib import domains as D  # noqa: E402
from quality_lib.stats import (  # noqa: E402
    EpisodeRecord,
    Summary,
    format_table,
    group,
    speed_ratio,
    summarize_records,
)

DOMAINS = ("rocksample_7_8", "rocksample_11_11", "rocksample_15_15", "tag")
#: RockSample with the -100 actions declared as invalid actions (same dynamics and rewards;
#: see ``quality_lib.domains._LEGAL_PRECONDITIONS``); not part of "all"
VARIANTS = tuple(f"{d}_legal" for d in DOMAINS if d.startswith("rocksample"))
POMDP_PY_DOMAIN = "rocksample_7_8"
POMDP_PY_VENV = HERE / ".venv-pomdp-py"
POMDP_PY_SCRIPT = HERE / "pomdp_py_rocksample.py"

#: Published figures: mean discounted return at 1 s per move, discount 0.95.
PUBLISHED = {
    "rocksample_7_8": "POMCP ≈ 20.71 ± 0.21, SARSOP ≈ 21.39; goal ≥ 21.0",
    "rocksample_11_11": "POMCP ≈ 20.01 ± 0.23, AR-DESPOT ≈ 21.75, SARSOP ≈ 21.56; goal ≥ 21.5",
    "rocksample_15_15": "POMCP 12.23 ± 0.32 (≈ 15.32 with preferred actions), "
    "AR-DESPOT 18.57 ± 0.30; goal ≥ 18.6",
    "tag": "POMCP −7.14 ± 0.28, AR-DESPOT −6.26 ± 0.28, SARSOP ≈ −6.03; goal ≥ −6.3",
}

#: SolverConfig fields the runner sets itself (per episode or from its own flags).
_OWN_FIELDS = {"seed", "extra", "time_per_move", "sims_per_move", "particles", "pomcp", "despot"}

log = logging.getLogger("quality")


# ---- rospomdp's episodes: one sweep ----------------------------------------------------------


def model_folder(domain: str, seed: int, workdir: str | Path, horizon: int) -> Path:
    """The RDDL folder of ``domain`` for the episode with ``seed``.

    RockSample(15, 15) gets a new layout per seed, written under ``workdir``. So do the
    ``_legal`` variants, and every domain when ``horizon`` is not the default.
    """
    base, legal = (domain[: -len("_legal")], True) if domain.endswith("_legal") else (domain, False)
    if base not in DOMAINS or (legal and domain not in VARIANTS):
        raise ValueError(f"unknown domain {domain!r}; expected one of {DOMAINS + VARIANTS}")
    if base == "rocksample_15_15":
        out = Path(workdir) / "models" / f"{domain}_seed{seed}_h{horizon}"
        return D.write_rocksample(D.rocksample_15_15(seed), out, horizon, legal)
    if horizon == D.HORIZON and not legal:
        return D.committed_models()[base]
    out = Path(workdir) / "models" / f"{domain}_h{horizon}"
    if base == "tag":
        return D.write_model(out, D.tag_domain(), D.tag_instance(horizon=horizon))
    spec = {"rocksample_7_8": D.ROCKSAMPLE_7_8, "rocksample_11_11": D.ROCKSAMPLE_11_11}[base]
    return D.write_rocksample(spec, out, horizon, legal)


_COMPILED: dict[str, Any] = {}


def compiled_model(folder: Path, cache_dir: str | None = None) -> Any:
    """Read + compile ``folder`` once per process (the machine code comes from numba's cache)."""
    key = str(folder)
    if key not in _COMPILED:
        from rospomdp.compile import compile_model
        from rospomdp.io.rddl import read_rddl

        _COMPILED[key] = compile_model(read_rddl(folder), cache_dir=cache_dir)
    return _COMPILED[key]


def planners(ns: argparse.Namespace) -> list[str]:
    """The ``--planner`` names, each once (a single name is accepted as a string too)."""
    names = [ns.planner] if isinstance(ns.planner, str) else ns.planner
    return list(dict.fromkeys(names))


def planner_label(planner: str) -> str:
    return "rospomdp" if planner == "pomcp" else f"rospomdp-{planner}"


def _given(folder: Path) -> str:
    """The model's path as the sweep records it: relative to benchmarks/ when inside it, so
    configuration ids (and a resumed sweep) do not depend on where the checkout is."""
    try:
        return str(folder.resolve().relative_to(HERE))
    except ValueError:
        return str(folder.resolve())


def sweep_spec(ns: argparse.Namespace, domains: Sequence[str], workdir: str) -> Any:
    """The sweep of this run: one model per domain (one per seed for RockSample(15, 15), a
    layout each), the one planner, the flags' settings fixed, seeds S .. S + N - 1."""
    from rospomdp.execution.sweep import SweepModel, SweepPlanner, SweepSpec
    from rospomdp.solvers.base import SolverConfig, SolverConfigError

    t = ns.time if ns.time and ns.time > 0 else None
    if t is None and ns.sims is None:
        raise SystemExit("quality.py: give --time > 0 or --sims")
    solver = solver_overrides(ns)
    try:  # refuse bad flags now, not in a worker after the models compiled
        SolverConfig.from_settings(
            {**solver, "time_per_move": t, "sims_per_move": ns.sims, "particles": ns.particles}
        )
    except SolverConfigError as exc:
        raise SystemExit(f"quality.py: {exc}") from None
    seeds = tuple(range(ns.seed, ns.seed + ns.episodes))
    models = []
    for d in domains:
        per_seed = d.startswith("rocksample_15_15")
        for s in seeds if per_seed else seeds[:1]:
            folder = model_folder(d, s, workdir, ns.horizon)
            models.append(SweepModel(d, str(folder.resolve()), _given(folder), {},
                                     (s,) if per_seed else None))  # fmt: skip
    despot = solver.get("despot")  # the DESPOT planner's own: other planners keep their ids
    settings = {
        **{k: v for k, v in solver.items() if k != "despot"},
        "time_per_move": t,
        "sims_per_move": ns.sims,
        "particles": ns.particles,
        "max_steps": ns.horizon,
        "goal_belief": None,
        "depth_to_go": True,
    }
    output = ns.output or Path(workdir) / "sweep"
    return SweepSpec(
        source=str(HERE / "quality.py"),
        models=tuple(models),
        planners=tuple(
            SweepPlanner(
                planner_label(p), p, {"despot": despot} if despot and p == "despot" else {}
            )
            for p in planners(ns)
        ),
        grid=(),
        fixed=settings,
        seeds=seeds,
        output=str(Path(output).resolve()),
        backend=ns.backend,
        address=ns.address,
        workers=ns.workers,
        cache_dir=_cache_dir(domains, workdir),
    )


def _cache_dir(domains: Sequence[str], workdir: str) -> str | None:
    # one model per RockSample(15, 15) episode: keep their compiled code with the run, not in
    # the user's cache
    if any("rocksample_15_15" in d for d in domains):
        return str(Path(workdir) / "numba-cache")
    return None


def run_ours(spec: Any, progress: bool = True, report: bool = False) -> list[EpisodeRecord]:
    """Run the sweep (skipping the episodes its results table already has) and turn each row
    of the table, with its episode log, into an ``EpisodeRecord``."""
    from rospomdp.execution.sweep import run_sweep

    def cb(done: int, total: int, row: dict[str, Any] | None) -> None:
        if row is None:
            if done:
                print(f"[sweep] {done}/{total} episodes already in {spec.output}",
                      file=sys.stderr, flush=True)  # fmt: skip
            return
        print(
            f"[{row['model']} {row['planner']}] {done}/{total} seed {row['seed']}: return "
            f"{row['discounted_return']:.2f} in {row['steps']} steps",
            file=sys.stderr,
            flush=True,
        )

    result = run_sweep(spec, progress=cb if progress else None, report=report)
    if report and result.report is not None:
        print(f"[sweep] report: {result.report}", file=sys.stderr)
    return [record_of(row, Path(spec.output)) for row in result.rows]


def record_of(row: dict[str, Any], output: Path) -> EpisodeRecord:
    """One row of the sweep's table as an ``EpisodeRecord``; the per-move simulations and
    planning seconds, and the belief re-seeds, come from the episode's log."""
    from rospomdp.execution.log import read_log

    log_path = output / "logs" / row["config"] / f"episode-{row['seed']}.jsonl"
    records = read_log(log_path)
    steps = [r for r in records if r.get("type") == "step"]
    reseeded = sum(
        r.get("type") == "event" and r.get("event") == "belief_reseeded" for r in records
    )
    return EpisodeRecord(
        domain=row["model"],
        planner=row["planner"],
        seed=int(row["seed"]),
        discounted=float(row["discounted_return"]),
        undiscounted=float(row["total_reward"]),
        steps=int(row["steps"]),
        sims=tuple(int(r["planning"].get("simulations", 0)) for r in steps if r.get("planning")),
        plan_seconds=tuple(
            float(r["planning"].get("wall_time", 0.0)) for r in steps if r.get("planning")
        ),
        terminated=bool(row["reached_goal"]),
        lost=reseeded > 0,
        extra={
            "reason": row["reason"],
            "belief_reseeded": reseeded,
            "log": str(log_path),
            "config": row["config"],
            "actions": [r["action"] for r in steps],
        },
    )


def available_cpus() -> list[int]:
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def _progress(rec: EpisodeRecord, done: int, total: int) -> None:
    spm = sum(rec.sims) / len(rec.sims) if rec.sims else 0.0
    print(
        f"[{rec.domain} {rec.planner}] {done}/{total} seed {rec.seed}: return "
        f"{rec.discounted:.2f} in {rec.steps} steps, {spm:.0f} sims/move"
        + (" (lost)" if rec.lost else ""),
        file=sys.stderr,
        flush=True,
    )


# ---- pomdp_py side by side ------------------------------------------------------------------


def true_rock_qualities(compiled: Any, seed: int) -> list[bool]:
    """The rock qualities of the true world of episode ``seed`` (as run_one samples it)."""
    from rospomdp.execution.world import SimulatedWorld

    world = SimulatedWorld(compiled, seed=seed)
    state = compiled.state_to_dict(world.state)
    k = len(compiled.model.types["rock"].objects)
    return [bool(state[("good", (i,))]) for i in range(k)]


def run_pomdp_py(
    seeds: Sequence[int],
    time_per_move: float,
    horizon: int,
    particles: int,
    max_depth: int,
    workers: int,
    workdir: str,
    python: Path | None = None,
    extra_args: Sequence[str] = (),
    progress: bool = True,
) -> list[EpisodeRecord]:
    """pomdp_py's POMCP on pomdp_py's RockSample(7, 8), with the same seeds and true worlds."""
    python = python or (POMDP_PY_VENV / "bin" / "python")
    if not python.exists():
        raise FileNotFoundError(
            f"{python} does not exist: run `bash benchmarks/pomdp_py_env.sh` to create the "
            "pomdp_py venv (or pass --pomdp-py-episodes 0 to skip pomdp_py)"
        )
    folder = model_folder(POMDP_PY_DOMAIN, 0, workdir, horizon)
    compiled = compiled_model(folder)
    spec = D.ROCKSAMPLE_7_8
    goods = [true_rock_qualities(compiled, s) for s in seeds]
    layout = {"n": spec.n, "start": list(spec.start), "rocks": [list(r) for r in spec.rocks]}
    cmd = [
        str(python),
        str(POMDP_PY_SCRIPT),
        "--layout", json.dumps(layout),
        "--seeds", ",".join(str(s) for s in seeds),
        "--good", json.dumps(goods),
        "--time", str(time_per_move),
        "--horizon", str(horizon),
        "--discount", str(D.DISCOUNT),
        "--max-depth", str(max_depth),
        "--particles", str(particles),
        "--workers", str(max(1, min(workers, len(seeds)))),
        *extra_args,
    ]  # fmt: skip
    out: list[EpisodeRecord] = []
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=str(HERE)) as proc:
        assert proc.stdout is not None
        for line in proc.stdout:
            if not line.startswith("RESULT "):
                continue
            d = json.loads(line[len("RESULT ") :])
            rec = EpisodeRecord(
                domain=POMDP_PY_DOMAIN,
                planner="pomdp_py",
                seed=int(d["seed"]),
                discounted=float(d["discounted"]),
                undiscounted=float(d["undiscounted"]),
                steps=int(d["steps"]),
                sims=tuple(int(x) for x in d["sims"]),
                plan_seconds=tuple(float(x) for x in d["plan_seconds"]),
                terminated=bool(d["exited"]),
                lost=bool(d.get("lost", False)),
                extra={"deprived": d.get("deprived", 0), "wall": d.get("wall")},
            )
            out.append(rec)
            if progress:
                _progress(rec, len(out), len(seeds))
        rc = proc.wait()
    if rc != 0:
        raise RuntimeError(f"pomdp_py run failed with exit code {rc}: {' '.join(cmd[:2])} ...")
    return sorted(out, key=lambda r: r.seed)


# ---- command line ---------------------------------------------------------------------------


def _solver_fields() -> list[tuple[dataclasses.Field[Any], Any]]:
    """The shared SolverConfig fields and PomcpConfig's, each a flat ``--solver-`` flag."""
    from rospomdp.solvers.base import PomcpConfig, SolverConfig

    out = []
    for cls in (SolverConfig, PomcpConfig):
        hints = typing.get_type_hints(cls)
        out += [(f, hints[f.name]) for f in dataclasses.fields(cls) if f.name not in _OWN_FIELDS]
    return out


def _converter(tp: Any) -> Any:
    """An argparse type for a SolverConfig annotation (``none`` means None where allowed)."""
    args = typing.get_args(tp)
    optional = type(None) in args
    base = next((a for a in args if a is not type(None)), tp) if args else tp

    def conv(text: str) -> Any:
        if optional and text.lower() in ("none", "null", ""):
            return None
        if base is bool:
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")
        if base is int:
            return int(float(text)) if "e" in text.lower() else int(text)
        if base is float:
            return float(text)
        return text

    conv.__name__ = getattr(base, "__name__", "value")
    return conv


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="benchmarks/quality.py",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--domain",
        nargs="+",
        default=["all"],
        help=f"domains to run: {', '.join(DOMAINS)} or all (default all)",
    )
    ap.add_argument("--episodes", type=int, default=100, help="episodes per domain (100)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first episode (0)")
    ap.add_argument(
        "--time",
        type=float,
        default=1.0,
        help="planning seconds per move (1.0); 0 with --sims for a sims budget",
    )
    ap.add_argument(
        "--sims",
        type=int,
        default=None,
        help="simulations per move (deterministic); with --time the first reached",
    )
    ap.add_argument("--particles", type=int, default=1000, help="belief particles (1000)")
    ap.add_argument(
        "--horizon",
        type=int,
        default=D.HORIZON,
        help=f"step cap per episode = planning horizon ({D.HORIZON})",
    )
    ap.add_argument(
        "--planner",
        nargs="+",
        default=["pomcp"],
        help="registered planner names: pomcp and/or despot, one sweep (pomcp)",
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=len(available_cpus()),
        help="episodes at once (default: the usable cores)",
    )
    ap.add_argument(
        "--pomdp-py-episodes",
        type=int,
        default=10,
        help="pomdp_py episodes on rocksample_7_8 (10; 0 skips pomdp_py)",
    )
    ap.add_argument(
        "--pomdp-py-max-depth",
        type=int,
        default=None,
        help="pomdp_py's POMCP depth (default: the horizon, like ours)",
    )
    ap.add_argument(
        "--pomdp-py-python",
        type=Path,
        default=None,
        help="python of the pomdp_py venv (default benchmarks/.venv-pomdp-py)",
    )
    ap.add_argument(
        "--workdir",
        type=Path,
        default=None,
        help="where generated models and compiled RockSample(15,15) code go "
        "(default: a temporary folder)",
    )
    ap.add_argument(
        "--output",
        type=Path,
        default=None,
        metavar="DIR",
        help="the sweep's folder: results table, episode logs, report.html; running again "
        "with the same DIR and flags resumes, skipping finished episodes (default: "
        "WORKDIR/sweep, no report)",
    )
    ap.add_argument(
        "--backend", default="local", choices=("local", "ray"),
        help="run the episodes on local processes (default) or as Ray tasks",
    )  # fmt: skip
    ap.add_argument("--address", default=None, metavar="ADDR", help="Ray cluster (with ray)")
    ap.add_argument("--json", type=Path, default=None, help="write every episode + summary")
    ap.add_argument(
        "--merge", type=Path, nargs="+", default=None, metavar="JSON",
        help="print one table from --json files of runs with the same settings; runs nothing",
    )  # fmt: skip
    ap.add_argument("--quiet", action="store_true", help="no per-episode progress on stderr")
    g = ap.add_argument_group("planner config (rospomdp.solvers.SolverConfig, one flag a field)")
    from rospomdp.solvers.base import SolverConfig

    defaults = SolverConfig()
    pomcp_names = {f.name for f in dataclasses.fields(defaults.pomcp)}
    for f, tp in _solver_fields():
        default = getattr(defaults.pomcp if f.name in pomcp_names else defaults, f.name)
        g.add_argument(
            f"--solver-{f.name.replace('_', '-')}",
            dest=f"solver__{f.name}",
            type=_converter(tp),
            default=None,
            metavar=tp.__name__ if isinstance(tp, type) else str(tp).replace("typing.", ""),
            help=f"{f.name} (default {default!r})",
        )
    g = ap.add_argument_group("DESPOT config (rospomdp.solvers.DespotConfig, one flag a field)")
    from rospomdp.solvers.base import DespotConfig

    dhints = typing.get_type_hints(DespotConfig)
    for f in dataclasses.fields(DespotConfig):
        g.add_argument(
            f"--despot-{f.name.replace('_', '-')}",
            dest=f"despot__{f.name}",
            type=_converter(dhints[f.name]),
            default=None,
            help=f"{f.metadata.get('help', f.name)} (default {f.default!r})",
        )
    return ap


def solver_overrides(ns: argparse.Namespace) -> dict[str, Any]:
    """The SolverConfig fields given on the command line (``despot``: a dict of the
    DespotConfig fields given, so the run's JSON records them as they were typed)."""
    from rospomdp.solvers.base import DespotConfig

    out: dict[str, Any] = {}
    for f, _ in _solver_fields():
        v = getattr(ns, f"solver__{f.name}", None)
        if v is not None:
            out[f.name] = v
    despot = {}
    for f in dataclasses.fields(DespotConfig):
        v = getattr(ns, f"despot__{f.name}", None)
        if v is not None:
            despot[f.name] = v
    if despot:
        out["despot"] = despot
    return out


def report(rows: Sequence[Summary]) -> str:
    """The result table, then the pomdp_py speed ratio where both ran."""
    text = format_table(rows, {**PUBLISHED, **{f"{d}_legal": p for d, p in PUBLISHED.items()}})
    theirs = next((s for s in rows if (s.domain, s.planner) == (POMDP_PY_DOMAIN, "pomdp_py")), None)
    for ours in rows:
        if theirs is None or ours.planner != "rospomdp":
            continue
        if not ours.domain.startswith(POMDP_PY_DOMAIN):
            continue
        r = speed_ratio(ours, theirs)
        text += (
            f"\n{ours.domain}: simulations per second, rospomdp / pomdp_py = "
            f"{ours.sims_per_second:.0f} / {theirs.sims_per_second:.0f} = {r:.1f}x"
            f"\n{ours.domain}: discounted return, rospomdp {ours.mean:.2f} ± "
            f"{ours.stderr:.2f} ({ours.episodes} episodes) vs pomdp_py {theirs.mean:.2f} ± "
            f"{theirs.stderr:.2f} ({theirs.episodes} episodes)"
        )
    return text


def run_settings(ns: argparse.Namespace) -> dict[str, Any]:
    """What must agree between chunks of one result (``--merge``)."""
    return {
        "time": ns.time, "sims": ns.sims, "particles": ns.particles, "horizon": ns.horizon,
        "planner": " ".join(planners(ns)), "solver": solver_overrides(ns),
    }  # fmt: skip


def merge(paths: Sequence[Path]) -> str:
    """The report of several ``--json`` files; refuses mixed settings or repeated seeds."""
    records: list[EpisodeRecord] = []
    settings: dict[str, Any] | None = None
    seen: dict[tuple[str, str, int], Path] = {}
    for path in paths:
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise SystemExit(f"quality.py --merge: cannot read {path}: {exc}") from exc
        got = data.get("settings")
        if got is None:
            raise SystemExit(f"quality.py --merge: {path} has no 'settings' (an older run?)")
        if settings is None:
            settings = got
        elif got != settings:
            raise SystemExit(
                f"quality.py --merge: {path} ran other settings:\n  {got}\nthan {paths[0]}:"
                f"\n  {settings}"
            )
        for d in data["episodes"]:
            rec = EpisodeRecord.from_dict(d)
            key = (rec.domain, rec.planner, rec.seed)
            if key in seen:
                raise SystemExit(
                    f"quality.py --merge: seed {rec.seed} of {rec.domain} ({rec.planner}) is in "
                    f"both {seen[key]} and {path}"
                )
            seen[key] = path
            records.append(rec)
    rows = [summarize_records(rs) for rs in group(records).values()]
    return report(rows) + f"\n\n{len(records)} episodes from {len(paths)} file(s); {settings}"


def main(argv: Sequence[str] | None = None) -> int:
    ns = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if ns.merge:
        print(merge(ns.merge))
        return 0
    domains = list(DOMAINS) if "all" in ns.domain else list(dict.fromkeys(ns.domain))
    for d in domains:
        if d not in DOMAINS + VARIANTS:
            raise SystemExit(
                f"quality.py: unknown domain {d!r}; expected one of {DOMAINS + VARIANTS}"
            )
    tmp = None
    if ns.workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="rospomdp-quality-")
        workdir = tmp.name
    else:
        ns.workdir.mkdir(parents=True, exist_ok=True)
        workdir = str(ns.workdir.resolve())
    try:
        t0 = time.perf_counter()
        spec = sweep_spec(ns, domains, workdir)
        records = run_ours(spec, not ns.quiet, report=ns.output is not None)
        if any(d.startswith(POMDP_PY_DOMAIN) for d in domains) and ns.pomdp_py_episodes > 0:
            if ns.time is None or ns.time <= 0:
                raise SystemExit("quality.py: pomdp_py runs on a time budget; give --time")
            seeds = [ns.seed + i for i in range(ns.pomdp_py_episodes)]
            records += run_pomdp_py(
                seeds, ns.time, ns.horizon, ns.particles,
                ns.pomdp_py_max_depth or ns.horizon, ns.workers, workdir,
                ns.pomdp_py_python, progress=not ns.quiet,
            )  # fmt: skip
        rows = [summarize_records(rs) for rs in group(records).values()]
        print(report(rows))
        print(
            f"\n{len(records)} episodes in {time.perf_counter() - t0:.0f} s; "
            f"{ns.workers} worker(s), {ns.backend} backend; sweep table {spec.output}; "
            f"{ns.time or '-'} s / {ns.sims or '-'} sims per move; "
            f"{ns.particles} particles; horizon {ns.horizon}; planner {' '.join(planners(ns))} "
            f"{solver_overrides(ns) or '(defaults)'}"
        )
        if ns.json is not None:
            ns.json.write_text(json.dumps({
                "argv": list(argv) if argv is not None else sys.argv[1:],
                "settings": run_settings(ns),
                "summaries": [s.as_dict() for s in rows],
                "episodes": [r.as_dict() for r in records],
            }, indent=1, default=_json_default))  # fmt: skip
    finally:
        if tmp is not None:
            tmp.cleanup()
    return 0


def _json_default(o: Any) -> Any:
    if isinstance(o, float) and math.isnan(o):
        return None
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)


if __name__ == "__main__":
    sys.exit(main())
