"""Writing learned probabilities back into RDDL text: only the literals change.

Each CPF is found from its source line; inside it the k-th ``Bernoulli(...)`` /
``Discrete(...)`` of the text is the k-th of the CPF's expression (in reading order). A
Bernoulli's literals are matched to the leaves of its probability (a literal or an if/else
chain of literals) in order, a Discrete's by outcome label (``@value : p``); every matched
literal must hold the model's current value. A draw site that does not match is left as it is
and reported.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from rospomdp.learn.params import ParamSet, _leaves
from rospomdp.model.expr import Bernoulli, Discrete, to_text
from rospomdp.model.pomdp import Model

_NUM = re.compile(r"(?<![\w.@$?'])([-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?)(?![\w.])")
_CALL = re.compile(r"\b(Bernoulli|Discrete)\s*\(")
_PAIR = re.compile(r"(@?[\w-]+)\s*:\s*([-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?)")

#: (file, start offset, end offset, new text)
TextEdit = tuple[str, int, int, str]


def _close(text: str, i: int) -> int:
    """Offset just after the bracket that closes the one opened before ``i``."""
    depth = 1
    while i < len(text) and depth:
        c = text[i]
        depth += c in "([{"
        depth -= c in ")]}"
        i += 1
    return i


def _cpf_span(text: str, line: int) -> tuple[int, int]:
    starts = [0] + [m.end() for m in re.finditer("\n", text)]
    start = starts[min(line - 1, len(starts) - 1)]
    depth, i = 0, start
    while i < len(text):
        c = text[i]
        if c in "([{":
            depth += 1
        elif c in ")]}":
            depth -= 1
        elif c == ";" and depth <= 0:
            return start, i
        i += 1
    return start, len(text)


def rddl_edits(
    model: Model, ps: ParamSet, means: list[np.ndarray], fmt
) -> tuple[list[TextEdit], list[tuple[str, str]]]:
    """Text edits writing ``means`` (per parameter) into the RDDL sources, and the sites
    that could not be written (name, why)."""
    edits: list[TextEdit] = []
    unwritten: list[tuple[str, str]] = []
    texts: dict[str, str] = {}
    for f in model.fluents.values():
        if f.cpf is None or f.cpf.src is None or f.cpf.src.line is None:
            continue
        sites = [n for n in f.cpf.expr.walk() if isinstance(n, Bernoulli | Discrete)]
        ours = [
            n
            for n in sites
            if (isinstance(n, Discrete) and ps.discrete.get(id(n), (-1, ()))[0] >= 0)
            or (
                isinstance(n, Bernoulli)
                and any(ps.bernoulli.get(id(x), -1) >= 0 for x in _leaves(n.p) or [])
            )
        ]
        if not ours:
            continue
        file = f.cpf.src.file
        text = texts.setdefault(file, Path(file).read_text(encoding="utf-8"))
        start, end = _cpf_span(text, f.cpf.src.line)
        calls = []
        for m in _CALL.finditer(text, start, end):
            calls.append((m.group(1), m.end(), _close(text, m.end()) - 1))
        if len(calls) != len(sites) or any(
            kind != type(n).__name__ for (kind, _a, _b), n in zip(calls, sites, strict=False)
        ):
            unwritten.append((f.name, f"{f.cpf.src}: the draws in the text do not match the CPF"))
            continue
        for (kind, a, b), node in zip(calls, sites, strict=True):
            if node not in ours and not any(node is o for o in ours):
                continue
            if kind == "Bernoulli":
                assert isinstance(node, Bernoulli)
                leaves = _leaves(node.p) or []
                nums = [m for m in _NUM.finditer(text, a, b)]
                if len(nums) != len(leaves) or any(
                    abs(float(m.group(1)) - float(lf.value)) > 1e-9
                    for m, lf in zip(nums, leaves, strict=False)
                ):
                    unwritten.append(
                        (f.name, f"{f.cpf.src}: the literals of {to_text(node)} do not match")
                    )
                    continue
                for m, lf in zip(nums, leaves, strict=True):
                    pid = ps.bernoulli.get(id(lf), -1)
                    new = fmt(float(means[pid][0])) if pid >= 0 else ""
                    if pid >= 0 and float(new) != float(m.group(1)):
                        edits.append((file, m.start(1), m.end(1), new))
            else:
                assert isinstance(node, Discrete)
                pid, cats = ps.discrete[id(node)]
                pairs = {m.group(1): m for m in _PAIR.finditer(text, a, b)}
                for (v, p), c in zip(node.outcomes, cats, strict=True):
                    pm = pairs.get(to_text(v))
                    if pm is None or abs(float(pm.group(2)) - float(p.value)) > 1e-9:  # type: ignore[attr-defined]
                        unwritten.append((f.name, f"{f.cpf.src}: outcome {to_text(v)} not found"))
                        continue
                    new = fmt(float(means[pid][c]))
                    if float(new) != float(pm.group(2)):
                        edits.append((file, pm.start(2), pm.end(2), new))
    return edits, unwritten


def apply_edits(sources: list[str], edits: list[TextEdit], out: Path) -> list[Path]:
    """Copy ``sources`` into ``out`` and apply ``edits`` (offsets into the original texts)."""
    written = []
    for src in sources:
        text = Path(src).read_text(encoding="utf-8")
        for _f, a, b, new in sorted((e for e in edits if e[0] == src), key=lambda e: -e[1]):
            text = text[:a] + new + text[b:]
        target = out / Path(src).name
        target.write_text(text, encoding="utf-8")
        written.append(target)
    return written
