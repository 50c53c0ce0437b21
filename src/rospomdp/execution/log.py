"""The episode log: append-only JSON lines, one record per line, flushed and fsynced each step.

Record types: ``header`` (model hash and path, seed, config, world), ``step`` (action,
observation, reward, status, planning info, belief summary), ``event`` (re-seeded belief,
executor fault, retry, and the dispatcher's monitoring events ``runtime_overrun`` /
``stalled``, see ``monitor_record``), ``end`` (reason and totals). Nothing the robot reported is lost if the
planner dies: every step is on disk before the next decision starts, and ``read_log`` tolerates
a torn last line so ``run --resume LOG`` can continue the episode.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rospomdp.errors import RospomdpError

log = logging.getLogger(__name__)

LOG_VERSION = 1


class EpisodeLogError(RospomdpError):
    """The log cannot be read or does not belong to this model."""


class EpisodeLog:
    """Appends records to a JSON-lines file (or keeps them in memory when ``path`` is None)."""

    def __init__(self, path: str | Path | None, append: bool = False):
        self.path = Path(path) if path is not None else None
        self.records: list[dict[str, Any]] = []
        #: called with each record once it is on disk (an ``EpisodeObserver.on_record``)
        self.listeners: list[Callable[[dict[str, Any]], None]] = []
        self._fh = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if append:
                self._truncate_torn_tail()
            self._fh = open(self.path, "a" if append else "w", encoding="utf-8")

    def _truncate_torn_tail(self) -> None:
        """Drop a last line that was cut off mid-write (the planner died while writing)."""
        assert self.path is not None
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            log.warning("%s: dropping a torn last line of %d bytes", self.path, len(data) - cut)
            with open(self.path, "r+b") as f:
                f.truncate(cut)

    def write(self, record: dict[str, Any]) -> None:
        self.records.append(record)
        if self._fh is not None:
            self._fh.write(json.dumps(record, sort_keys=True, default=_jsonable) + "\n")
            self._fh.flush()
            os.fsync(self._fh.fileno())
        for listener in self.listeners:
            listener(record)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> EpisodeLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def monitor_record(t: int, action: str, event: dict[str, Any]) -> dict[str, Any]:
    """The ``event`` record of one monitoring event of step ``t`` (``event`` is
    ``runtime_overrun`` or ``stalled``; its other keys as the dispatcher sent them)."""
    return {**event, "type": "event", "t": t, "monitor": True, "step_action": action}


def _jsonable(x: Any) -> Any:
    try:
        import numpy as np

        if isinstance(x, np.integer):
            return int(x)
        if isinstance(x, np.floating):
            return float(x)
        if isinstance(x, np.ndarray):
            return x.tolist()
    except ImportError:  # pragma: no cover
        pass
    return str(x)


def read_log(path: str | Path) -> list[dict[str, Any]]:
    """Every complete record of a log; a torn last line is ignored, any other bad line raises."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").split("\n")
    except OSError as e:
        raise EpisodeLogError(f"{p}: cannot read the episode log: {e.strerror}") from e
    out = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as e:
            if i == len(lines):  # torn tail (no newline after it)
                log.warning("%s:%d: ignoring a torn last line", p, i)
                break
            raise EpisodeLogError(f"{p}:{i}: not a JSON record: {e.msg}") from e
    if not out or out[0].get("type") != "header":
        raise EpisodeLogError(f"{p}:1: an episode log starts with a header record")
    return out
