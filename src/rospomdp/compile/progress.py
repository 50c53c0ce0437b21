"""Progress of slow compiles, as log records that a front-end renders.

Library code wraps each compile in ``with compiling("model armadillo (step, 5 branches)"):``.
That logs to the ``rospomdp.compile.progress`` logger: a DEBUG record when the compile starts
and, when it ends, ``compiled <what> in 3.1 s`` at INFO if it took at least ``SLOW_SECONDS``
(DEBUG otherwise). Every record carries ``record.compile_task`` (a ``CompileTask``) and
``record.compile_phase`` (``"start"``, ``"done"`` or ``"failed"``), so a front-end can render
them however it likes.

The ready-made rendering is one call, made by the front-end only (library code never writes
to a stream itself)::

    show_compile_progress(sys.stderr)

On a terminal that shows a live line ``compiling model armadillo (step, 5 branches) … 3.1 s``
once a compile has run ``SLOW_SECONDS``, replaced by ``compiled ... in 3.4 s`` when it ends;
on anything else just that one final line. Other packages' compiles (the search kernel, the
belief updater) report the same way by wrapping their first call or import in ``compiling``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TextIO

LOGGER_NAME = "rospomdp.compile.progress"
#: compiles at least this long are reported (INFO record; the live line appears after it)
SLOW_SECONDS = 1.0

log = logging.getLogger(LOGGER_NAME)


@dataclass
class CompileTask:
    """One compile: what it compiles, when it started (``time.perf_counter``), how long it
    took (None while it runs)."""

    what: str
    started: float
    elapsed: float | None = None

    def seconds(self) -> float:
        """Elapsed seconds, so far or in total."""
        return self.elapsed if self.elapsed is not None else time.perf_counter() - self.started


@contextmanager
def compiling(what: str) -> Iterator[CompileTask]:
    """Report the compile in the ``with`` body (``what``: "model X (step, 5 branches)")."""
    task = CompileTask(what, time.perf_counter())
    log.debug("compiling %s", what, extra={"compile_task": task, "compile_phase": "start"})
    try:
        yield task
    except BaseException:
        task.elapsed = time.perf_counter() - task.started
        log.debug(
            "compiling %s failed after %.1f s",
            what,
            task.elapsed,
            extra={"compile_task": task, "compile_phase": "failed"},
        )
        raise
    task.elapsed = time.perf_counter() - task.started
    log.log(
        logging.INFO if task.elapsed >= SLOW_SECONDS else logging.DEBUG,
        "compiled %s in %.1f s",
        what,
        task.elapsed,
        extra={"compile_task": task, "compile_phase": "done"},
    )


class CompileProgressHandler(logging.Handler):
    """Renders ``compiling`` records on ``stream``: with ``live`` (default: ``stream`` is a
    terminal) a line ``compiling X … 3.1 s`` refreshed every ``interval`` seconds once a
    compile has run ``SLOW_SECONDS``, replaced by ``compiled X in 3.4 s``; without, only that
    final line. Compiles shorter than ``SLOW_SECONDS`` show nothing."""

    def __init__(self, stream: TextIO, live: bool | None = None, interval: float = 0.1):
        super().__init__(logging.DEBUG)
        self.stream = stream
        isatty = getattr(stream, "isatty", None)
        self.live = bool(isatty and isatty()) if live is None else live
        self.interval = interval
        self._tasks: list[CompileTask] = []
        self._state = threading.Lock()
        self._stop = threading.Event()
        self._ticker: threading.Thread | None = None
        self._shown = False
        self._saved: tuple[int, bool] | None = None  # the logger's (level, propagate)

    def emit(self, record: logging.LogRecord) -> None:
        task = getattr(record, "compile_task", None)
        phase = getattr(record, "compile_phase", None)
        if not isinstance(task, CompileTask):
            return
        try:
            with self._state:
                if phase == "start":
                    self._tasks.append(task)
                    if self.live and self._ticker is None:
                        self._ticker = threading.Thread(
                            target=self._tick, name="compile-progress", daemon=True
                        )
                        self._ticker.start()
                    return
                if task in self._tasks:
                    self._tasks.remove(task)
                self._clear()
                if phase == "done" and task.seconds() >= SLOW_SECONDS:
                    self.stream.write(f"compiled {task.what} in {task.seconds():.1f} s\n")
                self.stream.flush()
        except Exception:  # a closed stream must not break the compile
            self.handleError(record)

    def _clear(self) -> None:
        if self._shown:
            self.stream.write("\r\x1b[K")
            self._shown = False

    def _tick(self) -> None:
        while not self._stop.wait(self.interval):
            with self._state:
                if not self._tasks:
                    continue
                task = self._tasks[-1]
                sec = task.seconds()
                if sec < SLOW_SECONDS:
                    continue
                try:
                    self.stream.write(f"\r\x1b[Kcompiling {task.what} … {sec:.1f} s")
                    self.stream.flush()
                    self._shown = True
                except (OSError, ValueError):
                    return

    def close(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(timeout=1.0)
        with self._state:
            try:
                self._clear()
            except (OSError, ValueError):
                pass
        super().close()

    def remove(self) -> None:
        """Stop rendering: detach from the progress logger (restoring its level and
        propagation as ``show_compile_progress`` found them) and close."""
        lg = logging.getLogger(LOGGER_NAME)
        lg.removeHandler(self)
        if self._saved is not None:
            lg.setLevel(self._saved[0])
            lg.propagate = self._saved[1]
        self.close()


def show_compile_progress(
    stream: TextIO, live: bool | None = None, interval: float = 0.1
) -> CompileProgressHandler:
    """Render every compile's progress on ``stream`` (see ``CompileProgressHandler``); the
    records stop propagating to the root logger, so they are not printed twice. Undo with
    ``handler.remove()``."""
    handler = CompileProgressHandler(stream, live, interval)
    lg = logging.getLogger(LOGGER_NAME)
    handler._saved = (lg.level, lg.propagate)
    lg.setLevel(logging.DEBUG)
    lg.propagate = False
    lg.addHandler(handler)
    return handler
