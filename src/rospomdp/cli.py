"""The ``rospomdp`` command: argument parsing, what the user sees, and exit codes.

Each subcommand is two small functions: ``_add_<name>(subparsers)`` declares its arguments and
``cmd_<name>(args) -> int`` runs it. Exit codes: 0 success, 1 the model check failed, 2 bad
input or usage (a ``RospomdpError`` is shown as one ``error: ...`` line, no traceback), 3 an
internal error (a bug; ``-vv`` shows its traceback).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

from rospomdp.errors import ModelCheckError, RospomdpError

EXIT_OK = 0
EXIT_CHECK_FAILED = 1
EXIT_ERROR = 2
EXIT_INTERNAL = 3


# ----------------------------------------------------------------------------- shared
def load_with_notes(path: str, invalid_penalty: float | None = None) -> tuple[Any, list[str]]:
    """Load a model with the front-end its path calls for, plus the reader's notes."""
    from rospomdp.io.loader import load_model, model_kind

    options: dict[str, object] = {}
    if invalid_penalty is not None:
        options["invalid_penalty"] = invalid_penalty
    if model_kind(path) == "plp":
        from rospomdp.io.plp import read_plp_folder_full

        folder = read_plp_folder_full(path, invalid_penalty)
        return folder.model, folder.notes
    return load_model(path, **options), []


def _add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", metavar="MODEL", help="a PLP folder (with environment*.xml) or RDDL")
    p.add_argument(
        "--invalid-penalty",
        type=float,
        metavar="X",
        default=None,
        help="reward of an invalid action, e.g. -3400 (overrides the model's; PLP default -400)",
    )


# ----------------------------------------------------------------------------- check
def _add_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check",
        help="read and check a model; print what was built",
        description="Read a PLP folder or RDDL model, check it, and print objects, fluents, "
        "ground actions, observations, the initial belief, goal, reward, horizon and discount. "
        "Exit 0 only for a valid model.",
    )
    _add_model_args(p)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_check)


def cmd_check(args: argparse.Namespace) -> int:
    from rospomdp.model.check import check_model
    from rospomdp.model.summary import render_text, summarize

    model, notes = load_with_notes(args.path, args.invalid_penalty)
    check_model(model)
    summary = summarize(model, notes)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(render_text(summary))
        print("\nmodel OK")
    return EXIT_OK


# ----------------------------------------------------------------------------- main
#: Subcommands in the order ``--help`` lists them; add new ones here.
def _plan_commands() -> list[Callable[[argparse._SubParsersAction], None]]:
    from rospomdp.cli_plan import add_convert, add_demo, add_eval, add_ros, add_run

    return [add_run, add_eval, add_convert, add_demo, add_ros]


def _learn_command(sub: argparse._SubParsersAction) -> None:
    from rospomdp.cli_learn import add_learn

    add_learn(sub)


COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_check,
    *_plan_commands(),
    _learn_command,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rospomdp",
        description="Online POMDP planning for ROS robots described by PLPs or RDDL.",
    )
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="log more (-v info, -vv debug) to stderr"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split("\n"))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``rospomdp`` command line; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: --help (0) or a usage error (2)
        return int(e.code) if isinstance(e.code, int) else EXIT_ERROR
    level = (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s", stream=sys.stderr)
    try:
        return int(args.func(args))
    except ModelCheckError as e:
        print(f"error: the model has {len(e.faults)} fault(s):", file=sys.stderr)
        for f in e.faults:
            print(f"  {_one_line(f)}", file=sys.stderr)
        return EXIT_CHECK_FAILED
    except RospomdpError as e:
        print(f"error: {_one_line(e)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a bug, not bad input: say so; -vv shows the traceback
        if args.verbose >= 2:
            raise
        print(
            f"internal error: {type(e).__name__}: {_one_line(e)} (a bug in rospomdp; "
            "rerun with -vv for the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
