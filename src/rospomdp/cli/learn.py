"""``rospomdp learn``: estimate a model's probabilities and runtimes from episode logs; and the
``--world-model`` / ``--learn-every`` options of ``run`` and ``eval``.

Like ``app`` this module only parses arguments and shows results; the work is in
``rospomdp.learn``.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from rospomdp.cli.common import EXIT_OK


def add_learn(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "learn",
        help="estimate the model's probabilities and runtimes from episode logs",
        description="Estimate each PLP success, failure-to-observe and correct-observation "
        "probability (RDDL: each literal probability of a Bernoulli/Discrete draw) by EM over "
        "the hidden states of the logged episodes, with priors centred on the model's values; "
        "refit PLP runtime distributions from logged durations. Writes a model of the same "
        "kind to --out (only the learned literals differ) and a report.",
    )
    p.add_argument("path", metavar="MODEL", help="the model the logs were planned with")
    p.add_argument("logs", metavar="LOG", nargs="+", help="episode logs (files or folders)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the learned model")
    p.add_argument(
        "--prior-strength",
        type=float,
        default=10.0,
        metavar="N",
        help="weight of the model's values, in events (default 10)",
    )
    p.add_argument(
        "--logs-model",
        action="append",
        default=[],
        metavar="PATH",
        help="also accept logs planned with this model (same structure, other values); repeatable",
    )
    p.add_argument("--invalid-penalty", type=float, default=None, metavar="X")
    p.add_argument(
        "--max-states",
        type=int,
        default=20000,
        metavar="N",
        help="hidden states per step the exact smoother may track (default 20000)",
    )
    p.add_argument("--cache-dir", default=None)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_learn)


def cmd_learn(args: argparse.Namespace) -> int:
    from rospomdp.learn.api import learn, write_learned

    hashes = accepted_hashes(args.path, args.logs_model, args.invalid_penalty, args.cache_dir)
    result = learn(
        args.path,
        args.logs,
        args.prior_strength,
        hashes,
        args.invalid_penalty,
        args.max_states,
        args.cache_dir,
    )
    written = write_learned(result, args.out)
    if args.json:
        print(json.dumps(result.as_dict(), indent=2))
    else:
        print(render(result.as_dict()))
        print(f"\nwrote {len(written) - 1} changed file(s) and {written[-1]} into {args.out}")
    return EXIT_OK


def accepted_hashes(
    path: str, others: list[str], invalid_penalty: float | None, cache_dir: str | None
) -> set[str]:
    """Hashes of ``others``, each checked to have ``path``'s structure."""
    if not others:
        return set()
    from rospomdp.execution.session import compile_path
    from rospomdp.execution.world import check_compatible

    base = compile_path(path, invalid_penalty, cache_dir)
    out = set()
    for o in others:
        c = compile_path(o, base.model.invalid_penalty, cache_dir)
        check_compatible(base.model, c.model, o)
        out.add(c.model_hash)
    return out


def _ci(row: dict[str, Any], digits: int = 3) -> str:
    lo, hi = row["ci95"]
    return f"{lo:.{digits}f}..{hi:.{digits}f}"


def render(d: dict[str, Any]) -> str:
    """The report as a text table."""
    lines = [
        f"learned from {d['episodes_used']} episode(s), prior strength {d['prior_strength']:g}, "
        f"EM {d['em_iterations']} iteration(s){'' if d['em_converged'] else ' (NOT converged)'}, "
        f"log-likelihood {d['log_likelihood']:.2f}",
        "",
        f"{'parameter':<58} {'old':>7} {'new':>7}  {'95% interval':<13} {'events':>7}  note",
    ]
    for r in d["parameters"]:
        lines.append(
            f"{r['parameter']:<58} {r['old']:>7.4f} {r['new']:>7.4f}  {_ci(r):<13} "
            f"{r['events']:>7.1f}  {r['note']}"
        )
    if d["runtimes"]:
        lines += [
            "",
            f"{'runtime parameter':<58} {'old':>7} {'new':>7}  {'95% interval':<15} {'n':>5}  note",
        ]
        for r in d["runtimes"]:
            lines.append(
                f"{r['parameter']:<58} {r['old']:>7.3g} {r['new']:>7.3g}  {_ci(r, 2):<15} "
                f"{r['events']:>5}  {r['note']}"
            )
    if d["not_learned"]:
        lines += ["", "not learned:"]
        lines += [f"  {r['parameter']}: {r['why']}" for r in d["not_learned"]]
    if d["approximations"]:
        lines += ["", "approximate smoothing:"] + [f"  {a}" for a in d["approximations"]]
    if d["skipped"]:
        lines += ["", f"skipped {len(d['skipped'])} log(s):"]
        lines += [f"  {s['file']}:{s['line']}: {s['problem']}" for s in d["skipped"]]
    return "\n".join(lines)


# ---- hooks for run / eval -------------------------------------------------------------------
def add_world_model_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--world-model",
        default=None,
        metavar="TRUE_MODEL",
        help="simulate the world with this model (same objects, fluents and actions, other "
        "probabilities and runtimes); the planner plans with MODEL",
    )


def add_learn_every_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--learn-every",
        type=int,
        default=None,
        metavar="K",
        help="refit the model from all logs after every K episodes and plan the next ones "
        "with it (needs --log-dir for the logs and refitted models)",
    )
    p.add_argument(
        "--prior-strength",
        type=float,
        default=10.0,
        metavar="N",
        help="with --learn-every: weight of MODEL's values in each refit, in events (default 10)",
    )


def world_arg(args: argparse.Namespace) -> Any:
    """``run_one``/``evaluate``'s ``world``: the option number, or a ``WorldSpec`` whose true
    model was checked against MODEL here, before any worker starts."""
    if getattr(args, "world_model", None) is None:
        return args.world
    from rospomdp.execution.session import compile_path
    from rospomdp.execution.world import WorldSpec, true_world_for

    true_world_for(compile_path(args.path, args.invalid_penalty, args.cache_dir), args.world_model)
    return WorldSpec(args.world, args.world_model)


def cmd_eval_learning(args: argparse.Namespace) -> int:
    """``rospomdp eval --learn-every K``."""
    from rospomdp.cli.plan import episode_config, solver_config
    from rospomdp.errors import RospomdpError
    from rospomdp.learn.online import learn_while_acting

    if args.learn_every < 1:
        raise RospomdpError(f"--learn-every must be >= 1, got {args.learn_every}")
    if not args.log_dir:
        raise RospomdpError("--learn-every needs --log-dir DIR for the logs and refitted models")
    d = learn_while_acting(
        args.path,
        args.episodes,
        args.learn_every,
        args.solver,
        solver_config(args),
        episode_config(args),
        args.log_dir,
        world=world_arg(args),
        workers=args.workers,
        invalid_penalty=args.invalid_penalty,
        cache_dir=args.cache_dir,
        prior_strength=args.prior_strength,
    )
    if args.json:
        print(json.dumps(d, indent=2))
        return EXIT_OK
    print(f"{'block':>5} {'episodes':>8} {'success':>8} {'discounted return':>24}  model")
    for b in d["blocks"]:
        r = b["discounted_return"]
        print(
            f"{b['block']:>5} {b['episodes']:>8} {b['success_rate']:>8.3f} "
            f"{r['mean']:>+13.2f} ± {r['stderr']:<8.2f}  {b['model']}"
        )
    last = d["blocks"][-1]
    print(f"\nparameters after the last refit ({last['refit']}):")
    for k, v in last["parameters"].items():
        print(f"  {k:<60} {v:.4g}")
    return EXIT_OK
