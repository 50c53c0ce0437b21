"""RDDL source files: decoding, comment blanking, block discovery, line lookup and pragmas.

pyRDDLGym's AST carries no positions, so every error location is found here by searching the
comment-free text (comments are blanked in place, so line numbers stay those of the file).
Lines starting with ``//@`` are rospomdp pragmas (see docs/rddl.md); pyRDDLGym ignores them.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

from rospomdp.errors import ModelError, SourceRef

log = logging.getLogger(__name__)

#: Files a folder may hold RDDL in (ROS-POMDP ships instances as ``.rddl2``).
RDDL_SUFFIXES = (".rddl", ".rddl2")
MAX_BYTES = 20_000_000

_BLOCK = re.compile(r"\b(domain|non-fluents|instance)\s+([A-Za-z_][\w\-]*)\s*\{")
_COMMENT = re.compile(r"//[^\n]*")
_PRAGMA = re.compile(r"^[ \t]*//@(.*)$", re.MULTILINE)


@dataclass(frozen=True)
class Block:
    """One top-level block (``domain``, ``non-fluents`` or ``instance``) of a file."""

    kind: str
    name: str
    start: int  # offset of the keyword in the file's text
    end: int  # offset just past the closing brace
    file: RddlFile = field(repr=False, compare=False)

    @property
    def text(self) -> str:
        return self.file.clean[self.start : self.end]

    @property
    def first_line(self) -> int:
        return self.file.line_of(self.start)

    def ref(self, construct: str = "") -> SourceRef:
        return SourceRef(self.file.path, self.first_line, construct or f"{self.kind} {self.name}")


@dataclass
class RddlFile:
    """A decoded RDDL file: raw text, text with comments blanked, its blocks and pragmas."""

    path: str
    raw: str
    clean: str = ""
    blocks: list[Block] = field(default_factory=list)
    pragmas: list[tuple[int, str]] = field(default_factory=list)  # (line, text after //@)
    _line_starts: list[int] = field(default_factory=list, repr=False)

    def line_of(self, offset: int) -> int:
        """1-based line of a character offset."""
        lo, hi = 0, len(self._line_starts) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if self._line_starts[mid] <= offset:
                lo = mid
            else:
                hi = mid - 1
        return lo + 1

    def line_text(self, line: int) -> str:
        lines = self.raw.splitlines()
        return lines[line - 1].strip() if 0 < line <= len(lines) else ""


def decode(data: bytes, path: str) -> str:
    """UTF-8 if it is valid, else Latin-1 (every byte maps to a character): never fails."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        log.info("%s is not valid UTF-8; read as Latin-1", path)
        return data.decode("latin-1")


def blank_comments(text: str) -> str:
    """``//`` comments replaced by spaces of the same length (offsets and lines unchanged)."""
    return _COMMENT.sub(lambda m: " " * len(m.group(0)), text)


def load_file(path: str | Path) -> RddlFile:
    """Read, decode and index one RDDL file."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise ModelError(f"cannot read the file: {e.strerror}", SourceRef(str(p))) from e
    if len(data) > MAX_BYTES:
        raise ModelError(f"file is larger than {MAX_BYTES} bytes", SourceRef(str(p)))
    raw = decode(data, str(p)).replace("\r\n", "\n").replace("\r", "\n")
    f = RddlFile(str(p), raw)
    f.clean = blank_comments(raw)
    f._line_starts = [0] + [m.end() for m in re.finditer("\n", raw)]
    f.pragmas = [
        (raw.count("\n", 0, m.start()) + 1, m.group(1).strip()) for m in _PRAGMA.finditer(raw)
    ]
    pos = 0
    while True:
        m = _BLOCK.search(f.clean, pos)
        if m is None:
            break
        end = matching_brace(f.clean, m.end() - 1)
        if end is None:
            at = unclosed_bracket(f.clean, m.end() - 1)
            line = f.line_of(at)
            raise ModelError(
                f"the {m.group(1)} block '{m.group(2)}' is never closed: "
                f"'{f.clean[at]}' on this line has no matching '{_PAIRS[f.clean[at]]}'",
                SourceRef(f.path, line, f.line_text(line)),
                "close it (or remove it); brackets (, [ and { must nest",
            )
        # a trailing ';' after a block is tolerated by RDDL readers
        f.blocks.append(Block(m.group(1), m.group(2), m.start(), end, f))
        pos = end
    return f


_PAIRS = {"{": "}", "(": ")", "[": "]"}


def unclosed_bracket(text: str, open_at: int) -> int:
    """Offset of the bracket that breaks the nesting from ``open_at`` on: the innermost one
    still open when a wrong closer (or the end of the text) comes."""
    stack: list[int] = []
    for i in range(open_at, len(text)):
        c = text[i]
        if c in _PAIRS:
            stack.append(i)
        elif c in ")}]":
            if not stack or _PAIRS[text[stack[-1]]] != c:
                return stack[-1] if stack else i
            stack.pop()
            if not stack:
                return open_at
    return stack[-1] if stack else open_at


def matching_brace(text: str, open_at: int) -> int | None:
    """Offset just past the bracket matching the one at ``open_at`` (or None)."""
    pairs = _PAIRS
    stack: list[str] = []
    for i in range(open_at, len(text)):
        c = text[i]
        if c in pairs:
            stack.append(pairs[c])
        elif c in ")}]":
            if not stack or stack.pop() != c:
                return None
            if not stack:
                return i + 1
    return None


def snippet(text: str, start: int, limit: int = 100) -> str:
    """The construct starting at ``start``: up to its balanced closing bracket, one line."""
    m = re.compile(r"[\w\-']*\s*").match(text, start)
    j = m.end() if m else start
    if j < len(text) and text[j] == "_":  # aggregation: sum_{...} [...]
        k = text.find("{", j)
        close = matching_brace(text, k) if k >= 0 else None
        if close is not None:
            j = close
            while j < len(text) and text[j].isspace():
                j += 1
    end = matching_brace(text, j) if j < len(text) and text[j] in "([{" else None
    if end is None:
        nl = text.find("\n", start)
        end = min(len(text), start + limit) if nl < 0 else nl
    s = text[start:end]
    s = " ".join(s.split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def find(
    files: list[RddlFile], pattern: str, within: list[Block] | None = None, group: int = 0
) -> SourceRef | None:
    """Where ``pattern`` (a regex) first occurs in the comment-free text, with its snippet."""
    rx = re.compile(pattern)
    spans = (
        [(b.file, b.start, b.end) for b in within]
        if within
        else [(f, 0, len(f.clean)) for f in files]
    )
    for f, a, b in spans:
        m = rx.search(f.clean, a, b)
        if m:
            at = m.start(group)
            return SourceRef(f.path, f.line_of(at), snippet(f.clean, at))
    return None


def strip_dollar_objects(text: str) -> str:
    """RDDL's ``$object`` literals as bare names (pyRDDLGym 2.7 reads only the bare form).

    ``$name[`` is pyRDDLGym's external-function call and is left alone (refused elsewhere).
    """

    def repl(m: re.Match[str]) -> str:
        return m.group(0) if m.group(2) else " " + m.group(1)

    return re.sub(r"\$([A-Za-z_][\w\-]*)(\s*\[)?", repl, text)
