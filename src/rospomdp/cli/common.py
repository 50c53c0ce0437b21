"""What every ``rospomdp`` subcommand shares: exit codes, the argument parser class and value
types, and how status lines reach the user. A module of its own so that
``app`` and the subcommand modules (``plan``, ...) import it without importing each other.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, NoReturn

EXIT_OK = 0
EXIT_MODEL = 1
EXIT_ERROR = 2
EXIT_NOT_REACHED = 3
EXIT_INTERNAL = 4
EXIT_INTERRUPTED = 130
EXIT_PIPE = 141


# ----------------------------------------------------------------------------- parsing
class Parser(argparse.ArgumentParser):
    """argparse with a short error: the usage line, the error, and where the help is."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(EXIT_ERROR, f"error: {message} (see '{self.prog} --help')\n")


def model_path(text: str) -> str:
    """argparse type of a MODEL argument: an existing file or folder."""
    if not Path(text).exists():
        raise argparse.ArgumentTypeError(f"no such file or folder: {text}")
    return text


def int_at_least(low: int) -> Callable[[str], int]:
    """argparse type: an int >= ``low`` (``--episodes 0`` is refused, not run)."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {v}")
        return v

    parse.__name__ = f"int >= {low}"
    return parse


def probability(text: str) -> float:
    """argparse type: a probability in (0, 1]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {v:g}")
    return v


def plural(n: int, word: str) -> str:
    """``1 step``, ``2 steps``."""
    return f"{n} {word}{'' if n == 1 else 's'}"


# ----------------------------------------------------------------------------- status lines
def note(text: str) -> None:
    """A status line for the user (stderr, so ``--json`` output stays clean)."""
    print(text, file=sys.stderr, flush=True)


@contextmanager
def timed_phase(what: str, after: float = 1.0, stream: IO[str] | None = None) -> Iterator[None]:
    """Say what a slow phase does: on a terminal a spinner with the elapsed time appears once
    it has taken ``after`` seconds; when it took longer than that, one line with the time is
    left behind (the only output when stderr is not a terminal)."""
    err = stream or sys.stderr
    t0 = time.perf_counter()
    prog: Any = None
    lock = threading.Lock()
    done = False

    def show() -> None:
        nonlocal prog
        from rich.console import Console
        from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        with lock:
            if done:
                return
            prog = Progress(
                SpinnerColumn(),
                TextColumn(what),
                TimeElapsedColumn(),
                console=Console(file=err),
                transient=True,
            )
            prog.add_task(what, total=None)
            prog.start()

    timer = threading.Timer(after, show) if err.isatty() else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    try:
        yield
    finally:
        with lock:
            done = True
            if timer is not None:
                timer.cancel()
            if prog is not None:
                prog.stop()
        dt = time.perf_counter() - t0
        if dt > after:
            print(f"{what}: {dt:.1f} s", file=err, flush=True)


MODEL_HELP = "a PLP folder (with an environment*.xml), an RDDL file, or a folder of RDDL files"


def counting_bar(label: str, total: int | None, quiet: bool) -> tuple[Any, Any] | None:
    """A transient rich progress bar (description, bar, done/total, time left) on a terminal's
    stderr, as ``(progress, task)``; None when ``quiet`` or stderr is not a terminal."""
    if quiet or not sys.stderr.isatty():
        return None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    prog = Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        transient=True,
    )
    prog.start()
    return prog, prog.add_task(label, total=total)
