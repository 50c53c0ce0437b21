"""Merging the schema branches of the generated ``step`` into one statement sequence.

Schemas mostly run the same statements: the CPF cases that do not mention the action. Instead
of one ``if sch == k:`` branch per schema holding all of its statements, each branch's
top-level statements are aligned with the others' (a longest common subsequence of their
texts, local names renamed), and the merged sequence is emitted with each statement once where
that pays: one every live schema runs has no guard, a loop several run sits under
``if sch == i or sch == j:``, and what lies between those is an ``if``/``elif`` chain of each
schema's own statements. Every schema still runs exactly its own statements in its own order,
so it draws the same numbers and computes the same values; numba compiles a shared statement
once (its compile time grows with the number of statements and faster than linearly with the
number of loops).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from rospomdp.compile.codegen.emit import Block

#: names the emitter makes for one branch's locals: ``ExprEmitter.new`` temporaries (``t12``,
#: ``i3`` ...) and a branch's own intermediates (``b2_...``); every such name is assigned once
#: per emission, so the first statement that mentions it defines it
_LOCAL = re.compile(r"\b(?:[a-z]\d+|b\d+_\w+)\b")


@dataclass
class _Stmt:
    """One top-level statement of a branch (its first line and the lines nested under it)."""

    lines: list[str]
    #: the locals it defines, in order of first mention
    defs: list[str]
    #: every local it mentions, in order (defined here or read from an earlier statement)
    names: list[str]
    #: the text with its own locals numbered and earlier ones named by their defining
    #: statement's key and occurrence: statements to share are found among equal keys
    key: str


def _statements(lines: list[str], keys: dict[str, int]) -> list[_Stmt] | None:
    """``lines`` (one branch, indentation relative to the branch) as top-level statements,
    keyed (``keys`` numbers the key texts of every branch); None when a line is not a plain
    statement the split understands."""
    groups: list[list[str]] = []
    for line in lines:
        if line.startswith(" ") or line.startswith(("elif ", "else:")):
            if not groups:
                return None
            groups[-1].append(line)
        else:
            groups.append([line])
    seen: dict[str, str] = {}  # local -> its identity (defining statement's key, position)
    nth: dict[int, int] = {}
    out: list[_Stmt] = []
    for g in groups:
        text = "\n".join(g)
        if text.count("(") != text.count(")") or text.count("[") != text.count("]"):
            return None
        names = _LOCAL.findall(text)
        defs: list[str] = []
        for n in names:
            if n not in seen and n not in defs:
                defs.append(n)
        own = {n: f"@{k}" for k, n in enumerate(defs)}
        key = _rename(text, {**seen, **own})
        kid = keys.setdefault(key, len(keys))
        nth[kid] = nth.get(kid, 0) + 1  # the same text may define different values
        for k, n in enumerate(defs):
            seen[n] = f"#{kid}.{nth[kid]}.{k}#"
        out.append(_Stmt(g, defs, names, key))
    return out


def _rename(text: str, names: dict[str, str]) -> str:
    """``text`` with each local in ``names`` replaced by its value."""

    def one(mt: re.Match[str]) -> str:
        return names.get(mt.group(0), mt.group(0))

    return _LOCAL.sub(one, text)


def _lcs(a: list[str], b: list[str]) -> list[tuple[int, int]]:
    """Index pairs of a longest common subsequence of ``a`` and ``b``."""
    n, m = len(a), len(b)
    dp = [[0] * (m + 1) for _ in range(n + 1)]
    for i in range(n - 1, -1, -1):
        for j in range(m - 1, -1, -1):
            dp[i][j] = dp[i + 1][j + 1] + 1 if a[i] == b[j] else max(dp[i + 1][j], dp[i][j + 1])
    pairs = []
    i = j = 0
    while i < n and j < m:
        if a[i] == b[j]:
            pairs.append((i, j))
            i, j = i + 1, j + 1
        elif dp[i + 1][j] >= dp[i][j + 1]:
            i += 1
        else:
            j += 1
    return pairs


def merge_branches(branches: list[tuple[int, Block]]) -> Block | None:
    """The branches ``(schema index, block)`` as one block of guarded statement groups, or
    None when a branch cannot be split into statements (then keep the ``if``/``elif`` chain).
    A branch of just ``pass`` runs nothing."""
    keys: dict[str, int] = {}
    split = [
        (si, _statements([] if blk.lines == ["pass"] else blk.lines, keys)) for si, blk in branches
    ]
    if any(st is None for _, st in split):
        return None
    # the merged sequence: (key, {schema: statement})
    merged: list[tuple[str, dict[int, _Stmt]]] = []
    for si, stmts in split:
        assert stmts is not None
        pairs = _lcs([k for k, _ in merged], [s.key for s in stmts])
        nxt: list[tuple[str, dict[int, _Stmt]]] = []
        i = j = 0
        for pi, pj in [*pairs, (len(merged), len(stmts))]:
            nxt.extend(merged[i:pi])
            nxt.extend((s.key, {si: s}) for s in stmts[j:pj])
            if pi < len(merged):
                nxt.append((merged[pi][0], {**merged[pi][1], si: stmts[pj]}))
            i, j = pi + 1, pj + 1
        merged = nxt
    # emit each merged statement once for the schemas whose names agree (the locals it reads
    # were themselves merged), under the guard of the schemas that run it
    rename: dict[int, dict[str, str]] = {si: {} for si, _ in branches}
    items: list[tuple[tuple[int, ...], list[str]]] = []  # (schemas that run it, its text)
    every = tuple(sorted(si for si, _ in branches))
    for _, by in merged:
        copies: list[tuple[list[int], _Stmt]] = []
        for si in sorted(by):
            st = by[si]
            reads = [rename[si].get(n, n) for n in st.names if n not in st.defs]
            for members, rep in copies:
                rep_reads = [rename[members[0]].get(n, n) for n in rep.names if n not in rep.defs]
                if reads == rep_reads:
                    members.append(si)
                    rename[si].update(zip(st.defs, rep.defs, strict=True))
                    break
            else:
                copies.append(([si], st))
        for members, rep in copies:
            items.append((tuple(members), [_rename(ln, rename[members[0]]) for ln in rep.lines]))
    return _emit(items, every)


def _emit(items: list[tuple[tuple[int, ...], list[str]]], every: tuple[int, ...]) -> Block:
    """The merged statements as code: one every schema runs as it is; one with a loop that
    several (not all) run under ``if sch == i or sch == j:``; the others, runs of them between
    those, as one ``if``/``elif`` chain with each schema's own statements in order (a short
    statement shared by some schemas is repeated in each of their arms rather than splitting
    the chain)."""
    blk = Block()
    run: list[tuple[tuple[int, ...], list[str]]] = []

    def flush() -> None:
        arms: dict[int, list[str]] = {}
        for guard, text in run:
            for si in guard:
                arms.setdefault(si, []).extend(text)
        for j, si in enumerate(sorted(arms)):
            blk.emit(f"{'if' if j == 0 else 'elif'} sch == {si}:")
            for ln in arms[si]:
                blk.emit(ln, 1)
        run.clear()

    for guard, text in items:
        if guard == every:
            flush()
            for ln in text:
                blk.emit(ln)
        elif len(guard) > 1 and any(ln.lstrip().startswith("for ") for ln in text):
            flush()
            blk.emit("if " + " or ".join(f"sch == {si}" for si in guard) + ":")
            for ln in text:
                blk.emit(ln, 1)
        else:
            run.append((guard, text))
    flush()
    return blk
