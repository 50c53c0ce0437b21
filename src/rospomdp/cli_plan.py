"""The planning subcommands of ``rospomdp``: ``run`` (one episode) and ``eval`` (many).

Split from ``cli.py`` only to keep each file short; like it, this module parses arguments and
shows results, and leaves the work to ``rospomdp.execution.session``. Solver flags are made
from ``SolverConfig``'s fields, one flag per field, so the CLI and the config cannot drift.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from typing import Any

from rospomdp.cli_learn import add_learn_every_args, add_world_model_arg, world_arg

EXIT_OK = 0


# ---- solver flags, one per SolverConfig field ----------------------------------------------
def _field_help() -> dict[str, str]:
    from rospomdp.solvers.base import SolverConfig

    doc = SolverConfig.__doc__ or ""
    out: dict[str, str] = {}
    for m in re.finditer(r"\* ((?:``\w+``(?: / )?)+): (.*?)(?=\n    \* |\Z)", doc, re.S):
        text = " ".join(m.group(2).split())
        for name in re.findall(r"``(\w+)``", m.group(1)):
            out[name] = text
    return out


#: SolverConfig fields that have a dedicated, friendlier flag (or none).
_SPECIAL = {
    "time_per_move": "--time",
    "sims_per_move": "--sims",
    "particles": "--particles",
    "seed": "--seed",
    "extra": None,
}


def add_solver_args(p: argparse.ArgumentParser) -> None:
    from rospomdp.solvers import available_planners
    from rospomdp.solvers.base import SolverConfig

    g = p.add_argument_group("planner (SolverConfig fields)")
    g.add_argument(
        "--solver",
        default="pomcp",
        choices=available_planners(),
        help="planner to use (default: pomcp)",
    )
    budget = g.add_mutually_exclusive_group()
    budget.add_argument(
        "--time",
        type=float,
        metavar="SECONDS",
        default=None,
        help="planning time per decision (default 1.0)",
    )
    budget.add_argument(
        "--sims",
        type=int,
        metavar="N",
        default=None,
        help="simulations per decision instead of a time budget (deterministic)",
    )
    g.add_argument("--particles", type=int, default=80, help="belief particles (default 80)")
    helps = _field_help()
    for f in dataclasses.fields(SolverConfig):
        if f.name in _SPECIAL:
            continue
        flag = "--" + f.name.replace("_", "-")
        default = f.default
        h = helps.get(f.name, "") + f" (default: {default})"
        if isinstance(default, bool):
            g.add_argument(flag, type=_bool, metavar="BOOL", default=None, help=h)
        else:
            kind = {int: int, float: float, str: str}.get(type(default), None)
            if kind is None:  # Optional fields: infer from the annotation text
                ann = str(f.type)
                kind = int if "int" in ann else float if "float" in ann else str
            g.add_argument(flag, type=kind, default=None, dest=f.name, help=h)


def _bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def solver_config(args: argparse.Namespace) -> Any:
    from rospomdp.solvers.base import SolverConfig

    kw: dict[str, Any] = {}
    for f in dataclasses.fields(SolverConfig):
        if f.name not in _SPECIAL and getattr(args, f.name, None) is not None:
            kw[f.name] = getattr(args, f.name)
    if args.sims is not None:
        kw["sims_per_move"], kw["time_per_move"] = args.sims, None
    elif args.time is not None:
        kw["time_per_move"] = args.time
    kw["particles"] = args.particles
    kw["seed"] = args.seed
    return SolverConfig(**kw)


def episode_config(args: argparse.Namespace) -> Any:
    from rospomdp.execution.loop import EpisodeConfig

    return EpisodeConfig(
        seed=args.seed,
        particles=args.particles,
        max_steps=args.max_steps,
        goal_belief=args.goal_belief,
    )


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", metavar="MODEL", help="a PLP folder (with environment*.xml) or RDDL")
    p.add_argument(
        "--world",
        type=int,
        metavar="N",
        default=None,
        help="fix the true world to option N of the initial choice (1-based)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--max-steps",
        type=int,
        default=None,
        metavar="N",
        help="step limit (default: the horizon for RDDL, 100 for PLP models)",
    )
    p.add_argument(
        "--goal-belief",
        type=float,
        default=0.99,
        metavar="P",
        help="stop when P(goal) >= P under the belief, for executors that do not "
        "report the goal (default 0.99)",
    )
    p.add_argument(
        "--invalid-penalty",
        type=float,
        metavar="X",
        default=None,
        help="reward of an invalid action (overrides the model's)",
    )
    p.add_argument("--cache-dir", default=None, help="compiled-model cache folder")
    add_world_model_arg(p)
    add_solver_args(p)


# ---- run ------------------------------------------------------------------------------------
def add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="plan and act until the goal, printing each step",
        description="Plan online with POMCP over a particle belief and act in a "
        "simulated world (default) or on a robot through a dispatcher.",
    )
    _add_common(p)
    p.add_argument("--log", default=None, metavar="FILE", help="write the episode log (JSONL)")
    p.add_argument(
        "--resume",
        default=None,
        metavar="LOG",
        help="continue an interrupted episode from its log (same belief)",
    )
    p.add_argument(
        "--executor",
        default="sim",
        metavar="sim|tcp://HOST:PORT|legacy://HOST:PORT",
        help="where actions run: the simulated world (default), a rospomdp "
        "dispatcher (tcp://), or an original ROS-POMDP dispatcher (legacy://)",
    )
    p.add_argument("--token", default=None, help="shared token for a non-loopback dispatcher")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_run)


def _executor(args: argparse.Namespace, compiled: Any) -> Any:
    if args.executor in ("sim", None):
        return None
    from rospomdp.execution.dispatcher import DispatcherExecutor

    episode = None
    if args.resume:  # same request ids as the interrupted run: nothing is executed twice
        from rospomdp.execution.log import read_log

        episode = read_log(args.resume)[0].get("episode")
    return DispatcherExecutor.for_model(
        args.executor, compiled.model, token=args.token, episode=episode
    )


def cmd_run(args: argparse.Namespace) -> int:
    from rospomdp.execution.session import compile_path

    compiled = compile_path(args.path, args.invalid_penalty, args.cache_dir)
    return _run_and_report(args, compiled, _executor(args, compiled))


def _run_and_report(args: argparse.Namespace, compiled: Any, executor: Any) -> int:
    from rospomdp.execution.session import run_one

    out = sys.stdout

    def show(rec: Any) -> None:
        if args.json:
            return
        belief = "  ".join(f"{k}={v:.2f}" for k, v in rec.belief.items())
        r = "" if rec.reward is None else f"  r={rec.reward:+.0f}"
        sims = rec.planning.get("simulations", 0)
        print(
            f"{rec.t + 1:3d}  {rec.action:<55} -> {rec.observation or rec.status:<15}{r}"
            f"  [{sims} sims]  {belief}",
            file=out,
            flush=True,
        )

    try:
        result = run_one(
            compiled,
            args.solver,
            solver_config(args),
            episode_config(args),
            world=world_arg(args) if executor is None else args.world,
            executor=executor,
            log_path=getattr(args, "log", None),
            on_step=show,
            resume=getattr(args, "resume", None),
        )
    finally:
        if executor is not None:
            executor.close()
    summary = result.as_dict()
    pt = result.planning_times
    summary["mean_planning_time"] = sum(pt) / len(pt) if pt else 0.0
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        rewarded = any(r.reward is not None for r in result.records)
        money = (
            f"total reward {result.total_reward:+.1f}, discounted return "
            f"{result.discounted_return:+.1f}"
            if rewarded
            else "rewards not reported by the executor"
        )
        print(
            f"\n{result.reason}: {result.steps} steps, {money}, "
            f"{summary['mean_planning_time']:.2f} s planning per decision"
        )
    return EXIT_OK if result.reached_goal else 3


# ---- eval -----------------------------------------------------------------------------------
def add_eval(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="run seeded episodes in parallel and summarise them",
        description="Run N seeded episodes (seeds SEED..SEED+N-1) in parallel "
        "processes; print success rate, discounted and undiscounted return with "
        "95% confidence intervals, mean steps and planning time per decision.",
    )
    _add_common(p)
    p.add_argument("--episodes", type=int, default=20, metavar="N")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="K",
        help="parallel processes (default: the number of cores)",
    )
    p.add_argument("--log-dir", default=None, help="write each episode's log here")
    add_learn_every_args(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=cmd_eval)


def cmd_eval(args: argparse.Namespace) -> int:
    from rospomdp.execution.session import evaluate

    if args.learn_every is not None:
        from rospomdp.cli_learn import cmd_eval_learning

        return cmd_eval_learning(args)
    progress_cb, close = _progress(args.episodes, quiet=args.json)
    try:
        res = evaluate(
            args.path,
            args.episodes,
            args.solver,
            solver_config(args),
            episode_config(args),
            world=world_arg(args),
            workers=args.workers,
            invalid_penalty=args.invalid_penalty,
            cache_dir=args.cache_dir,
            log_dir=args.log_dir,
            progress=progress_cb,
        )
    finally:
        close()
    d = res.as_dict()
    if args.json:
        print(json.dumps(d, indent=2))
        return EXIT_OK
    lo, hi = d["success_rate_ci95"]
    print(f"episodes            {res.episodes}")
    print(f"success rate        {d['success_rate']:.3f}  (95% CI {lo:.3f}..{hi:.3f})")
    for key, label in (
        ("discounted_return", "discounted return"),
        ("undiscounted_return", "undiscounted return"),
        ("steps", "steps"),
        ("planning_time_per_decision", "planning s/decision"),
    ):
        s = d[key]
        print(
            f"{label:<19} {s['mean']:+.2f} ± {s['stderr']:.2f} (s.e.)  "
            f"95% CI {s['ci95_low']:+.2f}..{s['ci95_high']:+.2f}"
        )
    print(f"wall time           {res.wall_time:.1f} s")
    return EXIT_OK


def _progress(total: int, quiet: bool) -> tuple[Any, Any]:
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    prog = Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        transient=True,
    )
    prog.start()
    task = prog.add_task("episodes", total=total)
    ok = [0]

    def cb(done: int, n: int, res: dict[str, Any]) -> None:
        ok[0] += bool(res["reached_goal"])
        prog.update(task, completed=done, description=f"episodes (goal {ok[0]}/{done})")

    return cb, prog.stop


# ---- convert --------------------------------------------------------------------------------
def add_convert(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="write a model in another format (RDDL)",
        description="Write any model (PLP-built ones included) as an RDDL domain "
        "and instance that pyRDDLGym parses and rospomdp reads back to the same "
        "ground model.",
    )
    p.add_argument("path", metavar="MODEL", help="a PLP folder or RDDL model")
    p.add_argument("--to", choices=["rddl"], default="rddl", help="output format (rddl)")
    p.add_argument("outdir", metavar="OUTDIR", help="folder to write into (created)")
    p.add_argument(
        "--invalid-penalty",
        type=float,
        metavar="X",
        default=None,
        help="reward of an invalid action (overrides the model's)",
    )
    p.set_defaults(func=cmd_convert)


def cmd_convert(args: argparse.Namespace) -> int:
    from rospomdp.io.loader import load_model
    from rospomdp.io.rddl import convert_to_rddl
    from rospomdp.model.check import check_model

    options: dict[str, object] = {}
    if args.invalid_penalty is not None:
        options["invalid_penalty"] = args.invalid_penalty
    model = load_model(args.path, **options)
    check_model(model)
    for path in convert_to_rddl(model, args.outdir):
        print(f"wrote {path}")
    return EXIT_OK


# ---- demo -----------------------------------------------------------------------------------
EXAMPLE = "examples/armadillo"


def add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="the ARMadillo task, in simulation or through real ROS",
        description="Plan the ARMadillo can-fetching task. With --ros: start a "
        "rosmaster on a free loopback port, the simulated robot node (skills as "
        "ROS services), the dispatcher, and plan through TCP -> dispatcher -> "
        "rospy services.",
    )
    p.add_argument("--model", default=EXAMPLE, help=f"model folder (default {EXAMPLE})")
    p.add_argument("--ros", action="store_true", help="act through real ROS services")
    p.add_argument("--log", default=None, metavar="FILE", help="write the episode log (JSONL)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    g = p.add_argument_group("episode")
    g.add_argument(
        "--world",
        type=int,
        metavar="N",
        default=1,
        help="true world: 1 = can at the corridor, 2 = outside lab 211 (default 1)",
    )
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--max-steps", type=int, default=None, metavar="N")
    g.add_argument("--goal-belief", type=float, default=0.99, metavar="P")
    g.add_argument("--invalid-penalty", type=float, metavar="X", default=None)
    g.add_argument("--cache-dir", default=None)
    add_solver_args(p)
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from rospomdp.execution.session import compile_path

    args.path = args.model
    compiled = compile_path(args.model, args.invalid_penalty, args.cache_dir)
    if not args.ros:
        return _run_and_report(args, compiled, None)
    from rospomdp.execution.dispatcher import DispatcherExecutor
    from rospomdp.ros.launch import launch_armadillo

    print(
        f"starting rosmaster, the simulated robot (world {args.world}) and the dispatcher ...",
        file=sys.stderr,
    )
    with launch_armadillo(args.model, world=args.world, seed=args.seed) as stack:
        print(f"dispatcher at {stack.url}", file=sys.stderr)
        executor = DispatcherExecutor.for_model(stack.url, compiled.model)
        return _run_and_report(args, compiled, executor)


# ---- ros scaffold ---------------------------------------------------------------------------
def add_ros(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ros", help="ROS integration tools (scaffold)")
    rs = p.add_subparsers(dest="ros_command", metavar="TOOL", required=True)
    s = rs.add_parser(
        "scaffold",
        help="generate a skill-mapping file and .srv definitions",
        description="Write a skill-mapping file for the dispatcher and one .srv "
        "definition per action schema, from the model's action parameters.",
    )
    s.add_argument("path", metavar="MODEL")
    s.add_argument("outdir", metavar="OUTDIR")
    s.add_argument("--package", default="rospomdp_skills", help="ROS package name of the .srv")
    s.set_defaults(func=cmd_ros_scaffold)


def cmd_ros_scaffold(args: argparse.Namespace) -> int:
    from rospomdp.io.loader import load_model
    from rospomdp.ros.scaffold import scaffold

    for path in scaffold(load_model(args.path), args.outdir, package=args.package):
        print(f"wrote {path}")
    return EXIT_OK
