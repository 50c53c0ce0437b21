"""The ``report`` and ``sweep`` subcommands, and the ``--report`` / ``--backend`` flags that
``run`` and ``eval`` share. Like ``app``: arguments, progress bars and what the user sees;
the work is in ``rospomdp.report`` and ``rospomdp.execution.sweep``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from rospomdp.cli.common import EXIT_OK, counting_bar, int_at_least


# ---- flags shared with run / eval -----------------------------------------------------------
def add_report_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--report",
        default=None,
        metavar="FILE",
        help="write a self-contained HTML report of the result to FILE at the end",
    )
    p.add_argument(
        "--log-root",
        type=int,
        default=5,
        metavar="N",
        help="root actions recorded per decision in the log and shown in the report "
        "(default 5; 0: all the root considered)",
    )
    add_record_flags(p)


def add_record_flags(p: argparse.ArgumentParser) -> None:
    """``--record-search N`` / ``--record-depth D``: log each decision's search tree."""
    p.add_argument(
        "--record-search",
        type=int_at_least(0),
        default=0,
        metavar="N",
        help="also log each decision's search tree: the N most visited branches per node "
        "(actions, then observations), shown expandable in the report (default 0: off, "
        "logs stay small)",
    )
    p.add_argument(
        "--record-depth",
        type=int_at_least(1),
        default=3,
        metavar="D",
        help="action levels of the recorded search tree below the root (default 3)",
    )


def add_backend_flags(p: argparse.ArgumentParser) -> None:
    from rospomdp.execution.backends import BACKENDS

    p.add_argument(
        "--backend",
        default="local",
        choices=BACKENDS,
        help="where episodes run: local processes (default) or Ray tasks "
        '(needs the ray extra: pip install -e ".[ray]")',
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="Ray cluster to use with --backend ray (default: start a local Ray)",
    )


def prepare_run_report(args: argparse.Namespace) -> None:
    """``run --report`` without ``--log``: log to a temporary file the report is made from."""
    if getattr(args, "report", None) and not args.log and not getattr(args, "resume", None):
        fd, name = tempfile.mkstemp(prefix="rospomdp-run-", suffix=".jsonl")
        os.close(fd)
        args.log = name
        args._temp_log = name


def write_run_report(args: argparse.Namespace) -> None:
    if not getattr(args, "report", None):
        return
    from rospomdp.report import write_report

    source = args.resume or args.log
    label = Path(args.path).name or args.path
    try:
        out = write_report([source], args.report, labels=[label], title=f"rospomdp run: {label}")
    finally:
        temp = getattr(args, "_temp_log", None)
        if temp:
            os.unlink(temp)
    print(f"report: {out}", file=sys.stderr)


def write_eval_report(args: argparse.Namespace, result: dict[str, Any]) -> None:
    """The report of an ``eval``: from its logs with ``--log-dir``, else from its rows."""
    if not getattr(args, "report", None):
        return
    from rospomdp.report import write_report
    from rospomdp.report.data import evaluation_from_eval_json
    from rospomdp.report.render import render_html

    label = Path(args.path).name or args.path
    title = f"rospomdp eval: {label}"
    if args.log_dir:
        out = write_report([args.log_dir], args.report, labels=[label], title=title)
    else:
        from rospomdp.cli.plan import solver_config

        ev = evaluation_from_eval_json(result, label, args.path)
        ev.settings = {"model": label, "world": args.world, "planner": args.solver}
        ev.settings.update(solver_config(args).settings())
        ev.settings.pop("seed", None)
        out = Path(args.report)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(render_html([ev], title=title), encoding="utf-8")
    print(f"report: {out}", file=sys.stderr)


# ---- report ---------------------------------------------------------------------------------
def add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="write a self-contained HTML report of episode logs and evaluations",
        description="Read episode logs (.jsonl), `eval --log-dir` folders, `eval --json` "
        "output or `sweep` folders and write one HTML file that opens offline: a comparison "
        "of all inputs on shared axes, and per episode its timeline, belief marginals, "
        "cumulative reward, planning times and each decision's root search.",
    )
    p.add_argument("inputs", nargs="+", metavar="PATH", help="log, log folder, eval JSON, sweep")
    p.add_argument("-o", "--output", default="report.html", metavar="FILE", help="report.html")
    p.add_argument(
        "--label",
        action="append",
        default=None,
        help="name of an input in the report (once per input, in order; default: its name)",
    )
    p.add_argument("--title", default="rospomdp report")
    p.add_argument(
        "--max-episodes",
        type=int,
        default=50,
        metavar="N",
        help="episodes shown in detail per evaluation (default 50; all are in the tables)",
    )
    p.set_defaults(func=cmd_report)


def _report_progress() -> tuple[Any, Any, Any]:
    """A spinner counting files read, then evaluations drawn (when stderr is a terminal)."""
    if not sys.stderr.isatty():
        return None, None, lambda: None
    from rich.progress import Progress, SpinnerColumn, TextColumn

    prog = Progress(SpinnerColumn(), TextColumn("{task.description}"), transient=True)
    prog.start()
    task = prog.add_task("reading", total=None)
    count = [0]

    def on_file(path: str) -> None:
        count[0] += 1
        prog.update(task, description=f"read {count[0]} file(s): {Path(path).name}")

    def on_eval(done: int, total: int) -> None:
        prog.update(task, description=f"drew {done} of {total} evaluation(s)")

    return on_file, on_eval, prog.stop


def cmd_report(args: argparse.Namespace) -> int:
    from rospomdp.report import load_inputs, render_html

    on_file, on_eval, stop = _report_progress()
    try:
        evals = load_inputs(args.inputs, args.label, progress=on_file)
        page = render_html(
            evals, title=args.title, max_episodes=args.max_episodes, progress=on_eval
        )
    finally:
        stop()
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return EXIT_OK


# ---- sweep ----------------------------------------------------------------------------------
def add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a grid of models x planners x settings x seeds; table and report",
        description="Run every combination of a sweep file's models, planners, settings and "
        "seeds on local processes or Ray, writing results.csv / results.json (one row per "
        "episode with every setting), each episode's log and report.html into the output "
        "folder. Run it again to resume: finished episodes are not run again.",
    )
    p.add_argument("spec", metavar="SWEEP.yaml", help="the sweep file (see README: Sweeps)")
    p.add_argument("-o", "--output", default=None, metavar="DIR", help="output folder")
    p.add_argument("--workers", type=int, default=None, metavar="K", help="parallel workers")
    p.add_argument(
        "--backend", default=None, choices=("local", "ray"), help="overrides the file's backend"
    )
    p.add_argument("--address", default=None, metavar="ADDR", help="Ray cluster address")
    p.add_argument("--no-report", action="store_true", help="do not write report.html")
    add_record_flags(p)
    p.add_argument("--json", action="store_true", help="print the run's totals as JSON")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from rospomdp.execution.sweep import load_sweep_spec, run_sweep

    spec = load_sweep_spec(args.spec)
    overrides = {
        k: v
        for k, v in (
            ("output", args.output),
            ("workers", args.workers),
            ("backend", args.backend),
            ("address", args.address),
        )
        if v is not None
    }
    if args.record_search:
        overrides.update(record_search=args.record_search, record_depth=args.record_depth)
    spec = spec.with_overrides(**overrides)
    cb, stop = _sweep_progress(quiet=args.json)
    try:
        out = run_sweep(spec, progress=cb, report=not args.no_report)
    finally:
        stop()
    if args.json:
        print(json.dumps(out.as_dict(), indent=2))
        return EXIT_OK
    print(
        f"{out.total} episodes: {out.ran} run now, {out.skipped} already done "
        f"({spec.backend} backend, {out.wall_time:.1f} s)"
    )
    for name in ("csv", "json", "report"):
        path = getattr(out, name)
        if path is not None:
            print(f"wrote {path}")
    return EXIT_OK


def _sweep_progress(quiet: bool) -> tuple[Any, Any]:
    bar = counting_bar("sweep", None, quiet)
    if bar is None:
        return None, lambda: None
    prog, task = bar

    def cb(done: int, total: int, row: dict[str, Any] | None) -> None:
        what = f"sweep: {row['label']} seed {row['seed']}" if row else "sweep"
        prog.update(task, completed=done, total=total, description=what)

    return cb, prog.stop
