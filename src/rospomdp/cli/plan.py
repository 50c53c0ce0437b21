"""The planning subcommands of ``rospomdp``: ``run`` (one episode) and ``eval`` (many).

Split from ``app`` only to keep each file short; like it, this module parses arguments and
shows results, and leaves the work to ``rospomdp.execution.session``. Solver flags are made
from the fields of ``SolverConfig`` and its planner parts (``PomcpConfig``, flags without a
prefix; ``DespotConfig``, ``--despot-``), one flag per field in one help group per planner, so
the CLI and the config cannot drift.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path
from typing import Any

from rospomdp.cli.common import (
    EXIT_ERROR,
    EXIT_NOT_REACHED,
    EXIT_OK,
    MODEL_HELP,
    counting_bar,
    int_at_least,
    model_path,
    note,
    plural,
    probability,
)
from rospomdp.cli.learn import add_learn_every_args, add_world_model_arg, world_arg
from rospomdp.cli.report import (
    add_backend_flags,
    add_report_flag,
    prepare_run_report,
    write_eval_report,
    write_run_report,
)


# ---- solver flags, one per field of SolverConfig, PomcpConfig and DespotConfig ----------
def _field_help(f: dataclasses.Field[Any]) -> str:
    """A config field's flag help: its ``help`` metadata and its default (argparse lists
    the choices)."""
    text = f.metadata.get("help", "")
    default = f.default
    shown = (
        "none"
        if default is None
        else str(default).lower()
        if isinstance(default, bool)
        else default
    )
    return f"{text} (default: {shown})"


#: SolverConfig fields that have a dedicated, friendlier flag (or none).
_SPECIAL = {
    "time_per_move": "--time",
    "sims_per_move": "--sims",
    "particles": "--particles",
    "seed": "--seed",
    "pomcp": None,
    "despot": None,
    "extra": None,
}


def _flag_type(f: dataclasses.Field[Any]) -> Any:
    if isinstance(f.default, bool):
        return _bool
    kind = {int: int, float: float, str: str}.get(type(f.default))
    if kind is None:  # Optional fields: from the annotation text
        ann = str(f.type)
        kind = int if "int" in ann else float if "float" in ann else str
    return _optional(kind) if "None" in str(f.type) else kind


def _add_fields(g: Any, cls: type, prefix: str, dest_prefix: str, skip: Any) -> None:
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        flag = "--" + prefix + f.name.replace("_", "-")
        kind = _flag_type(f)
        choices = f.metadata.get("choices")
        # choices shown, not enforced by argparse: the config's own check says "did you mean"
        if kind is _bool:
            metavar = "BOOL"
        elif choices:
            metavar = "{" + ",".join(choices) + "}"
        else:
            metavar = f.name.upper()
        g.add_argument(
            flag, type=kind, default=None, dest=dest_prefix + f.name, metavar=metavar,
            help=_field_help(f),
        )  # fmt: skip


def add_solver_args(p: argparse.ArgumentParser) -> None:
    from rospomdp.solvers import available_planners
    from rospomdp.solvers.base import DEFAULT_PLANNER, DespotConfig, PomcpConfig, SolverConfig

    g = p.add_argument_group("planner, both planners (rospomdp.solvers.SolverConfig)")
    g.add_argument(
        "--solver",
        default=DEFAULT_PLANNER,
        choices=available_planners(),
        help=f"planner to use (default: {DEFAULT_PLANNER})",
    )
    budget = g.add_mutually_exclusive_group()
    budget.add_argument(
        "--time",
        type=float,
        metavar="SECONDS",
        default=None,
        help="planning time per decision (default: 1.0)",
    )
    budget.add_argument(
        "--sims",
        type=int,
        metavar="N",
        default=None,
        help="simulations (POMCP) or trials (DESPOT) per decision instead of a time budget, "
        "which makes plans deterministic (default: the time budget)",
    )
    g.add_argument("--particles", type=int, default=80, help="belief particles (default: 80)")
    _add_fields(g, SolverConfig, "", "", _SPECIAL)
    pg = p.add_argument_group("POMCP (rospomdp.solvers.PomcpConfig, with --solver pomcp)")
    _add_fields(pg, PomcpConfig, "", "pomcp__", ())
    d = p.add_argument_group("DESPOT (rospomdp.solvers.DespotConfig, the default --solver)")
    _add_fields(d, DespotConfig, "despot-", "despot__", ())


def _bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def _optional(kind: Any) -> Any:
    """``kind``, or None for the text ``none`` (a field whose None means automatic)."""

    def conv(text: str) -> Any:
        return None if text.lower() == "none" else kind(text)

    conv.__name__ = kind.__name__
    return conv


def solver_config(args: argparse.Namespace) -> Any:
    from rospomdp.solvers.base import DespotConfig, PomcpConfig, SolverConfig

    kw: dict[str, Any] = {}
    for f in dataclasses.fields(SolverConfig):
        if f.name not in _SPECIAL and getattr(args, f.name, None) is not None:
            kw[f.name] = getattr(args, f.name)
    for name, cls in (("pomcp", PomcpConfig), ("despot", DespotConfig)):
        own = {
            f.name: getattr(args, f"{name}__{f.name}")
            for f in dataclasses.fields(cls)
            if getattr(args, f"{name}__{f.name}", None) is not None
        }
        if own:
            kw[name] = cls(**own)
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
        log_root=getattr(args, "log_root", 5),
        record_search=getattr(args, "record_search", 0),
        record_depth=getattr(args, "record_depth", 3),
    )


#: the help of the episode flags ``run``, ``eval`` and ``demo`` share
WORLD_HELP = "fix the true world to option N (1-based) of the initial choice (default: sampled)"
SEED_HELP = "random seed of the world, the belief and the planner (default 0)"
MAX_STEPS_HELP = "step limit (default: the model's; the horizon for RDDL, 100 for PLP)"
GOAL_BELIEF_HELP = (
    "stop when the belief gives the goal probability >= P, for executors that do not "
    "report the goal (default 0.99)"
)
PENALTY_HELP = "reward of an invalid action (default: the model's)"
CACHE_HELP = "compiled-model cache folder (default: $ROSPOMDP_CACHE or ~/.cache/rospomdp/compiled)"


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", metavar="MODEL", type=model_path, help=MODEL_HELP)
    p.add_argument("--world", type=int_at_least(1), metavar="N", default=None, help=WORLD_HELP)
    p.add_argument("--seed", type=int_at_least(0), metavar="S", default=0, help=SEED_HELP)
    p.add_argument(
        "--max-steps", type=int_at_least(1), default=None, metavar="N", help=MAX_STEPS_HELP
    )
    p.add_argument(
        "--goal-belief", type=probability, default=0.99, metavar="P", help=GOAL_BELIEF_HELP
    )
    p.add_argument("--invalid-penalty", type=float, metavar="X", default=None, help=PENALTY_HELP)
    p.add_argument("--cache-dir", default=None, metavar="DIR", help=CACHE_HELP)
    add_world_model_arg(p)
    add_solver_args(p)


def _compile(args: argparse.Namespace, path: str) -> Any:
    """Load, check and compile the model, showing the compiler's own progress records
    (``rospomdp.compile.progress``: what compiles, for how long)."""
    from rospomdp.compile.progress import show_compile_progress
    from rospomdp.execution.session import compile_path

    if not _PROGRESS_SHOWN:
        _PROGRESS_SHOWN.append(show_compile_progress(sys.stderr))
    return compile_path(path, args.invalid_penalty, args.cache_dir)


#: the compile-progress handler, installed once per process
_PROGRESS_SHOWN: list[Any] = []


def _announce(args: argparse.Namespace, command: str, path: str) -> None:
    """The first line a run prints: what it is about to do (before the slow imports)."""
    budget = f"{args.sims} simulations" if args.sims is not None else f"{args.time or 1.0:g} s"
    world = f", world {args.world}" if args.world is not None else ""
    note(
        f"rospomdp {command}: {path} with {args.solver} ({budget} per decision, "
        f"{args.particles} particles, seed {args.seed}{world})"
    )


# ---- run ------------------------------------------------------------------------------------
def add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        usage="%(prog)s MODEL [options]",
        help="plan and act until the goal, printing each step",
        description="Plan online over a particle belief (AR-DESPOT by default, POMCP with "
        "--solver pomcp) and act in a simulated world (default) or on a robot through a "
        "dispatcher.",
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
        "--outcome",
        default=None,
        metavar="SYMBOL|none",
        help="with --resume, when the interrupted run sent an action whose outcome nobody "
        "knows (legacy mode, or the dispatcher and its call keeper both died): after checking "
        "the robot, what it observed (an observation symbol, e.g. success) or 'none' if it did "
        "not run; recorded in the log",
    )
    p.add_argument(
        "--executor",
        default="sim",
        metavar="sim|tcp://HOST:PORT|legacy://HOST:PORT",
        help="where actions run: the simulated world (default), a rospomdp "
        "dispatcher (tcp://), or an original ROS-POMDP dispatcher (legacy://)",
    )
    p.add_argument("--token", default=None, help="shared token for a non-loopback dispatcher")
    _add_ros_topics_flag(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_report_flag(p)
    p.set_defaults(func=cmd_run)


def _add_ros_topics_flag(p: argparse.ArgumentParser, extra: str = "") -> None:
    p.add_argument(
        "--ros-topics",
        action="store_true",
        help="publish the belief, each action, observation and event on /rospomdp/{belief,"
        "action,observation,events} (std_msgs/String, JSON) to the ROS master at "
        f"ROS_MASTER_URI, for rostopic echo and rosbag record{extra}",
    )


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
    if args.outcome is not None and not args.resume:
        print("error: --outcome needs --resume LOG", file=sys.stderr)
        return 2
    if args.executor not in ("sim", None):  # a bad URL is refused before the model compiles
        from rospomdp.execution.dispatcher import parse_url

        parse_url(args.executor)
    _announce(args, "run", args.path)
    compiled = _compile(args, args.path)
    if args.outcome is not None:
        _record_operator_outcome(args.resume, args.outcome, compiled)
    prepare_run_report(args)
    code = _run_and_report(args, compiled, _executor(args, compiled))
    write_run_report(args)
    return code


def _record_operator_outcome(path: str, outcome: str, compiled: Any) -> None:
    """Append the operator's word on the action the interrupted run sent last (``--outcome``)
    to its log, where ``Episode.replay`` applies it."""
    from rospomdp.errors import RospomdpError
    from rospomdp.execution.log import EpisodeLog, read_log

    records = read_log(path)
    done = {r["t"] for r in records if r.get("type") == "step" and r.get("status") == "ok"}
    sent = [r for r in records if r.get("event") == "sent" and r["t"] not in done]
    if not sent:
        raise RospomdpError(f"{path}: no action waits for an outcome; resume without --outcome")
    name = sent[-1]["action"]
    if outcome != "none" and name in compiled.action_names:
        a = list(compiled.action_names).index(name)
        symbols = [*compiled.observation_symbols(a), "invalid"]
        if outcome not in symbols:
            raise RospomdpError(
                f"--outcome {outcome!r} for {name}: expected one of {', '.join(symbols)} or none"
            )
    with EpisodeLog(path, append=True) as elog:
        elog.write(
            {
                "type": "event",
                "t": sent[-1]["t"],
                "event": "operator_outcome",
                "action": sent[-1]["action"],
                "observation": None if outcome == "none" else outcome,
            }
        )


def _run_and_report(args: argparse.Namespace, compiled: Any, executor: Any) -> int:
    from rospomdp.execution.session import run_one

    out = sys.stdout

    def show(rec: Any) -> None:
        if args.json:
            return
        belief = "  ".join(f"{k}={v:.2f}" for k, v in rec.belief.items())
        r = "" if rec.reward is None else f"  r={rec.reward:+.0f}"
        sims = rec.planning.get("simulations", 0)
        line = (
            f"{rec.t + 1:3d}  {rec.action:<55} -> {rec.observation or rec.status:<15}{r}"
            f"  [{sims} sims]  {belief}"
        )
        print(line.rstrip(), file=out, flush=True)

    observer = None
    try:
        if getattr(args, "ros_topics", False):
            from rospomdp.ros.topics import TOPICS, TopicPublisher

            observer = TopicPublisher().start()
            note(f"publishing on {observer.topic('{' + ','.join(TOPICS) + '}')}")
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
            observer=observer,
        )
    finally:
        if executor is not None:
            executor.close()
        if observer is not None:
            observer.close()
    summary = result.as_dict()
    pt = result.planning_times
    summary["mean_planning_time"] = sum(pt) / len(pt) if pt else 0.0
    # a model without a goal succeeds by running to its end (the step limit)
    ended = result.reached_goal or (compiled.model.goal is None and result.reason == "step limit")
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
        reason = result.reason
        if compiled.model.goal is None and reason == "step limit":
            reason = "done (the model has no goal; it ran to its step limit)"
        print(
            f"\n{reason}: {plural(result.steps, 'step')}, {money}, "
            f"{summary['mean_planning_time']:.2f} s planning per decision"
        )
    return EXIT_OK if ended else EXIT_NOT_REACHED


# ---- eval -----------------------------------------------------------------------------------
def add_eval(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        usage="%(prog)s MODEL [--episodes N] [--workers K] [options]",
        help="run seeded episodes in parallel and summarise them",
        description="Run N seeded episodes (seeds SEED..SEED+N-1) in parallel "
        "processes; print success rate, discounted and undiscounted return with "
        "95% confidence intervals, mean steps and planning time per decision.",
    )
    _add_common(p)
    p.add_argument(
        "--episodes",
        type=int_at_least(1),
        default=20,
        metavar="N",
        help="how many episodes, with seeds SEED..SEED+N-1 (default 20)",
    )
    p.add_argument(
        "--workers",
        type=int_at_least(1),
        default=None,
        metavar="K",
        help="parallel processes (default: the number of cores)",
    )
    p.add_argument(
        "--log-dir",
        default=None,
        metavar="DIR",
        help="write each episode's log here (episode-SEED.jsonl)",
    )
    add_learn_every_args(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    add_backend_flags(p)
    add_report_flag(p)
    p.set_defaults(func=cmd_eval)


def cmd_eval(args: argparse.Namespace) -> int:
    from rospomdp.execution.session import evaluate

    if args.learn_every is not None:
        from rospomdp.cli.learn import cmd_eval_learning

        return cmd_eval_learning(args)
    _announce(args, "eval", args.path)
    has_goal = _compile(args, args.path).model.goal is not None  # workers load it from cache
    note(f"running {plural(args.episodes, 'episode')} ...")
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
            backend=args.backend,
            address=args.address,
        )
    finally:
        close()
    d = res.as_dict()
    write_eval_report(args, d)
    if args.json:
        print(json.dumps(d, indent=2))
        return EXIT_OK
    lo, hi = d["success_rate_ci95"]
    print(f"episodes            {res.episodes}")
    if has_goal:
        print(f"success rate        {d['success_rate']:.3f}  (95% CI {lo:.3f}..{hi:.3f})")
    else:
        print("success rate        n/a (the model has no goal)")
    for key, label, sign in (
        ("discounted_return", "discounted return", "+"),
        ("undiscounted_return", "undiscounted return", "+"),
        ("steps", "steps", ""),
        ("planning_time_per_decision", "planning s/decision", ""),
    ):
        s = d[key]
        print(
            f"{label:<19} {s['mean']:{sign}.2f} ± {s['stderr']:.2f} (s.e.)  "
            f"95% CI {s['ci95_low']:{sign}.2f}..{s['ci95_high']:{sign}.2f}"
        )
    print(f"wall time           {res.wall_time:.1f} s")
    return EXIT_OK


def _progress(total: int, quiet: bool) -> tuple[Any, Any]:
    bar = counting_bar("episodes", total, quiet)
    if bar is None:
        return None, lambda: None
    prog, task = bar
    ok = [0]

    def cb(done: int, n: int, res: dict[str, Any]) -> None:
        ok[0] += bool(res["reached_goal"])
        prog.update(task, completed=done, description=f"episodes (goal {ok[0]}/{done})")

    return cb, prog.stop


# ---- convert --------------------------------------------------------------------------------
def add_convert(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        usage="%(prog)s MODEL [--to rddl] OUTDIR",
        help="write a model in another format (RDDL)",
        description="Write any model (PLP-built ones included) as an RDDL domain "
        "and instance that pyRDDLGym parses and rospomdp reads back to the same "
        "ground model.",
    )
    p.add_argument("path", metavar="MODEL", type=model_path, help=MODEL_HELP)
    p.add_argument("--to", choices=["rddl"], default="rddl", help="output format (default rddl)")
    p.add_argument("outdir", metavar="OUTDIR", help="folder to write into (created)")
    p.add_argument("--invalid-penalty", type=float, metavar="X", default=None, help=PENALTY_HELP)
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


def _example_dir() -> str:
    """The ARMadillo example of this source tree (found from the package, not the current
    directory), else ``examples/armadillo`` relative to where the command runs."""
    here = Path(__file__).resolve().parents[3] / EXAMPLE  # src/rospomdp/cli/plan.py
    return str(here) if here.is_dir() else EXAMPLE


def add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        usage="%(prog)s [--ros] [--world N] [options]",
        help="the ARMadillo task, in simulation or through real ROS",
        description="Plan the ARMadillo can-fetching task. With --ros: roslaunch the "
        "example's ROS package (armadillo.launch: a rosmaster on a free loopback port, the "
        "simulated robot node, the dispatcher), plan through TCP -> dispatcher -> ROS "
        "services, and publish the episode on /rospomdp/* topics.",
    )
    p.add_argument(
        "--model",
        default=None,
        help=f"model folder (default: the repository's {EXAMPLE}, wherever demo runs from)",
    )
    p.add_argument("--ros", action="store_true", help="act through real ROS services")
    p.add_argument(
        "--ros-actions",
        action="store_true",
        help="with --ros: navigation is an actionlib action server (ros/mapping_action.yaml) "
        "whose runs take the PLP runtime x 0.05, with feedback",
    )
    _add_ros_topics_flag(p, " (on with --ros, to the launched master)")
    p.add_argument(
        "--bag",
        default=None,
        metavar="FILE",
        help="with --ros: record the /rospomdp/* topics into this rosbag (armadillo.launch's "
        "bag argument)",
    )
    p.add_argument("--log", default=None, metavar="FILE", help="write the episode log (JSONL)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    g = p.add_argument_group("episode")
    g.add_argument(
        "--world",
        type=int_at_least(1),
        metavar="N",
        default=1,
        help="true world: 1 = can at the corridor, 2 = outside lab 211 (default 1)",
    )
    g.add_argument("--seed", type=int_at_least(0), metavar="S", default=0, help=SEED_HELP)
    g.add_argument(
        "--max-steps", type=int_at_least(1), default=None, metavar="N", help=MAX_STEPS_HELP
    )
    g.add_argument(
        "--goal-belief", type=probability, default=0.99, metavar="P", help=GOAL_BELIEF_HELP
    )
    g.add_argument("--invalid-penalty", type=float, metavar="X", default=None, help=PENALTY_HELP)
    g.add_argument("--cache-dir", default=None, metavar="DIR", help=CACHE_HELP)
    add_solver_args(p)
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from rospomdp.execution.session import compile_path

    if args.bag is not None and not args.ros:
        print("error: --bag needs --ros", file=sys.stderr)
        return 2
    args.model = args.model or _example_dir()
    args.path = args.model
    compiled = compile_path(args.model, args.invalid_penalty, args.cache_dir)
    if not args.ros:
        return _run_and_report(args, compiled, None)
    from rospomdp.execution.dispatcher import DispatcherExecutor
    from rospomdp.ros.launch import launch_armadillo, terminate_on_signals

    print(
        f"roslaunch rospomdp_armadillo armadillo.launch world:={args.world}: rosmaster, the "
        "simulated robot and the dispatcher ...",
        file=sys.stderr,
    )
    # SIGTERM/SIGHUP end the demo like Ctrl-C: the stack below stops every child and removes
    # its temporary folders; the children also die with this process (PR_SET_PDEATHSIG)
    with (
        terminate_on_signals(),
        launch_armadillo(
            args.model,
            world=args.world,
            seed=args.seed,
            mapping=Path(args.model) / "ros" / "mapping_action.yaml" if args.ros_actions else None,
            time_scale=0.05 if args.ros_actions else None,
            bag=args.bag,
        ) as stack,
    ):
        print(f"dispatcher at {stack.url}, ROS master at {stack.master_uri}", file=sys.stderr)
        # this process publishes the episode to the launched master (``--ros-topics``)
        os.environ.update({k: stack.env()[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME")})
        os.environ.pop("ROS_HOSTNAME", None)
        args.ros_topics = True
        executor = DispatcherExecutor.for_model(stack.url, compiled.model)
        code = _run_and_report(args, compiled, executor)
    if args.bag is not None:  # closed by roslaunch's shutdown of its recorder
        note(f"recorded the episode in {args.bag}")
    return code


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
    s.add_argument("path", metavar="MODEL", type=model_path, help=MODEL_HELP)
    s.add_argument("outdir", metavar="OUTDIR", help="folder to write into (created)")
    s.add_argument(
        "--package",
        default="rospomdp_skills",
        help="ROS package name of the .srv files (default rospomdp_skills)",
    )
    s.add_argument(
        "--actions",
        default="",
        metavar="A,B",
        help="comma-separated action schemas to serve as actionlib action servers "
        "(an .action file and an action_server entry each) instead of services",
    )
    s.add_argument(
        "--runtime-quantile",
        type=float,
        default=0.99,
        metavar="Q",
        help="the runtime monitor stops a skill still running past this quantile of its PLP "
        "runtime distribution, reported as the PLP's failure (default 0.99)",
    )
    s.set_defaults(func=cmd_ros_scaffold)


def cmd_ros_scaffold(args: argparse.Namespace) -> int:
    from rospomdp.io.loader import load_model
    from rospomdp.ros.scaffold import scaffold

    actions = [a.strip() for a in args.actions.split(",") if a.strip()]
    if not 0.0 < args.runtime_quantile < 1.0:
        print(f"rospomdp: --runtime-quantile must be in (0, 1), got {args.runtime_quantile}",
              file=sys.stderr)  # fmt: skip
        return EXIT_ERROR
    for path in scaffold(load_model(args.path), args.outdir, package=args.package, actions=actions,
                         runtime_quantile=args.runtime_quantile):  # fmt: skip
        print(f"wrote {path}")
    return EXIT_OK
