"""Typed errors shared by every layer.

Every fault a user can cause names where it is (file, line, construct), what was expected and,
where we can guess, what to write instead. Library code raises these; only the ``cli`` package decides how
they are shown (one line, no traceback, non-zero exit).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True)
class SourceRef:
    """Where a construct came from: file, 1-based line (if known) and the construct's text."""

    file: str
    line: int | None = None
    construct: str = ""

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        return f"{where}: {self.construct}" if self.construct else where


class RospomdpError(Exception):
    """Base of every error rospomdp raises on purpose."""


class ModelError(RospomdpError):
    """A fault in a model or in the file it was read from."""

    def __init__(self, message: str, src: SourceRef | None = None, hint: str | None = None):
        self.message = message
        self.src = src
        self.hint = hint
        super().__init__(self.__str__())

    def __str__(self) -> str:
        text = f"{self.src}: {self.message}" if self.src else self.message
        if self.hint:
            text += f" ({self.hint})"
        return text


class ModelCheckError(ModelError):
    """``check_model`` found one or more faults; ``faults`` lists each with its source."""

    def __init__(self, faults: list[ModelError]):
        self.faults = faults
        lines = "\n".join(f"  {f}" for f in faults)
        super().__init__(f"the model has {len(faults)} fault(s):\n{lines}")

    def __str__(self) -> str:
        return self.message


def did_you_mean(name: str, candidates: Iterable[str]) -> str | None:
    """A 'did you mean …' hint for a near miss, or None."""
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else None
