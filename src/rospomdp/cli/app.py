"""The ``rospomdp`` command: argument parsing, what the user sees, and exit codes.

Each subcommand is two small functions: ``_add_<name>(subparsers)`` declares its arguments and
``cmd_<name>(args) -> int`` runs it. Every error a user can cause is one ``error: ...`` line on
stderr (a model check lists its faults under it), never a traceback. Exit codes (``EXIT_*``):

* 0 done (``run``/``demo``: the goal was reached or believed, or a model without a goal ran
  to its end);
* 1 the model is wrong: a reader error (file:line) or a fault ``check_model`` found;
* 2 usage or other bad input: a bad flag or value, a missing path, a log that does not fit;
* 3 ``run``/``demo`` stopped before the goal (step limit, or the executor could not go on);
* 4 internal error: a bug in rospomdp (``-vv`` shows its traceback);
* 130 interrupted (Ctrl-C); 141 the output pipe was closed (``| head``), as for SIGPIPE.
"""

from __future__ import annotations

import argparse
import atexit
import json
import logging
import os
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from rospomdp.cli.common import (
    EXIT_ERROR,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_MODEL,
    EXIT_OK,
    EXIT_PIPE,
    MODEL_HELP,
    Parser,
    model_path,
    plural,
    timed_phase,
)
from rospomdp.errors import ModelCheckError, ModelError, RospomdpError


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
    p.add_argument("path", metavar="MODEL", type=model_path, help=MODEL_HELP)
    p.add_argument(
        "--invalid-penalty",
        type=float,
        metavar="X",
        default=None,
        help="reward of an invalid action, e.g. -3400 (default: the model's; PLP -400)",
    )


# ----------------------------------------------------------------------------- check
def _add_check(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check",
        usage="%(prog)s MODEL [--json] [--invalid-penalty X]",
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
    from rospomdp.cli.plan import add_convert, add_demo, add_eval, add_ros, add_run
    from rospomdp.cli.report import add_report, add_sweep

    return [add_run, add_eval, add_convert, add_demo, add_ros, add_report, add_sweep]


def _learn_command(sub: argparse._SubParsersAction) -> None:
    from rospomdp.cli.learn import add_learn

    add_learn(sub)


COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_check,
    *_plan_commands(),
    _learn_command,
]


EPILOG = (
    "exit codes: 0 done; 1 the model is wrong; 2 usage or bad input; 3 run stopped before "
    "the goal; 4 internal error (a bug); 130 interrupted; 141 output pipe closed"
)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="rospomdp",
        description="Online POMDP planning for ROS robots described by PLPs or RDDL.",
        epilog=EPILOG,
    )
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="log more (-v info, -vv debug) to stderr"
    )
    parser.add_argument("--version", action="version", version=f"rospomdp {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in COMMANDS:
        add(sub)
    return parser


def _version() -> str:
    from rospomdp import __version__

    return __version__


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split("\n"))


#: user-facing errors of modules that do not derive from ``RospomdpError`` (the dispatcher
#: client and the stdlib-only wire format): (module, class), looked up only when loaded
_FOREIGN_USER_ERRORS = (
    ("rospomdp.execution.dispatcher", "DispatcherError"),
    ("rospomdp.protocol.wire", "ProtocolError"),
)


def _foreign_user_error(e: BaseException) -> bool:
    for module, name in _FOREIGN_USER_ERRORS:
        cls = getattr(sys.modules.get(module), name, None)
        if isinstance(cls, type) and isinstance(e, cls):
            return True
    return False


def _pipe_closed() -> int:
    """The reader of our stdout went away (``| head``): stop quietly. stdout is pointed at
    /dev/null so the interpreter's final flush does not complain again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a real file (captured by a test)
        pass
    return EXIT_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``rospomdp`` command line; returns the exit code."""
    try:
        return _main(argv)
    except BrokenPipeError:
        return _pipe_closed()


#: said when building the parser (which loads the planners) is slow: their shared numba
#: kernels compile on first use unless ``scripts/setup.sh`` compiled them
KERNELS_NOTE = "loading the planners (their numba kernels compile once if setup did not)"


def _main(argv: Sequence[str] | None) -> int:
    with timed_phase(KERNELS_NOTE, after=5.0):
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
        print(f"error: the model has {plural(len(e.faults), 'fault')}:", file=sys.stderr)
        for f in e.faults:
            print(f"  {_one_line(f)}", file=sys.stderr)
        return EXIT_MODEL
    except ModelError as e:
        print(f"error: {_one_line(e)}", file=sys.stderr)
        return EXIT_MODEL
    except RospomdpError as e:
        print(f"error: {_one_line(e)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        raise
    except OSError as e:  # a path the user gave: missing, not writable, already there
        where = f"{e.filename}: " if e.filename else ""
        print(f"error: {where}{e.strerror or _one_line(e)}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as e:  # a bug, not bad input: say so; -vv shows the traceback
        if _foreign_user_error(e):
            print(f"error: {_one_line(e)}", file=sys.stderr)
            return EXIT_ERROR
        if args.verbose >= 2:
            raise
        print(
            f"internal error: {type(e).__name__}: {_one_line(e)} (a bug in rospomdp; "
            "rerun with -vv for the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def console() -> NoReturn:
    """The ``rospomdp`` executable: ``main``, then ``exit_process``."""
    exit_process(main())


def exit_process(code: int) -> NoReturn:
    """End the process with ``code`` without the interpreter's teardown (the command line's one
    ``os._exit``). Tearing down numba's loaded machine code costs 0.3-0.6 s at exit (measured:
    the warm first decision of ``benchmarks/pomcp.py`` with and without it), longer than a
    warm ``rospomdp run`` takes to plan. What the teardown would do that matters is done first: the
    ``atexit`` handlers run (``logging.shutdown`` flushes and closes every log handler; Ray's and
    multiprocessing's clean up), then both standard streams are flushed. Episode logs are
    flushed and synced record by record, and every other file is written under ``with``. While
    a thread that is not a daemon still runs, the interpreter's normal exit waits for it
    instead."""
    if any(
        t.is_alive() and not t.daemon
        for t in threading.enumerate()
        if t is not threading.main_thread()
    ):
        sys.exit(code)
    atexit._run_exitfuncs()
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        code = _pipe_closed()
    except (OSError, ValueError):
        pass
    try:
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os._exit(code)
