"""rospomdp pragmas: ``//@`` comment lines that carry what plain RDDL cannot say.

pyRDDLGym (and any RDDL tool) skips them as comments. Statements end with ``;``::

    //@ invalid-penalty = -400;
    //@ episode-steps = 100;        (step limit of an episode, when it is not the horizon)
    //@ bounds fuel = 0 .. 10;
    //@ observes sense = obs_sense, obs_done;
    //@ choice {
    //@   0.6 "can in corridor" : object_at(can, corridor) = true;
    //@   0.4 : object_at(can, lab) = true, near(robot, lab) = false;
    //@ };
    //@ bernoulli 0.5 : object_at(can2, warehouse);
    //@ goal = 400;                  (last termination = goal, last reward term pays it)
    //@ noop = wait;                 (the name of the all-false action)
    //@ values obs_pick = failure, success;  (enum value names; the file has obs_pick-failure)
    //@ object-types loc;            (written as an enum for pyRDDLGym; an object type here)
    //@ meta pick "cost" = "100";     (ActionDef.meta of a PLP action)
    //@ copy at-now = at;            (interm at-now(?x) = at(?x) stands for at(?x))

The initial belief is the instance's ``init-state`` (facts), then each ``choice`` (exactly one
option's assignments apply, with its weight), then each ``bernoulli`` fact (true with p).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from rospomdp.errors import ModelError, SourceRef, did_you_mean
from rospomdp.model.pomdp import Assignment, BernoulliFact, Choice, ChoiceOption, Model, Value

_TOKEN = re.compile(
    r'\s*(?:(?P<str>"[^"]*")|(?P<num>-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)|'
    r"(?P<sym>\.\.|[{}();:,=])|(?P<id>[@$?]?[A-Za-z_][\w\-]*))"
)


@dataclass(frozen=True)
class Tok:
    kind: str
    text: str
    file: str
    line: int


@dataclass(frozen=True)
class Stmt:
    """One pragma statement: its head word and tokens."""

    head: str
    toks: tuple[Tok, ...]
    file: str
    line: int

    def ref(self) -> SourceRef:
        return SourceRef(self.file, self.line, "//@ " + " ".join(t.text for t in self.toks))


def _tokens(file: str, lines: list[tuple[int, str]]) -> list[Tok]:
    out: list[Tok] = []
    for line, text in lines:
        pos = 0
        while pos < len(text):
            if text[pos:].strip() == "":
                break
            m = _TOKEN.match(text, pos)
            if m is None or m.end() == pos:
                raise ModelError(
                    f"cannot read the pragma at '{text[pos:].strip()}'",
                    SourceRef(file, line, "//@" + text),
                )
            kind = m.lastgroup or "sym"
            out.append(Tok(kind, m.group(kind), file, line))
            pos = m.end()
    return out


def parse_all(files: list) -> list[Stmt]:  # list[RddlFile]
    """Every pragma statement of the files, split at top-level ``;``."""
    stmts: list[Stmt] = []
    for f in files:
        toks = _tokens(f.path, f.pragmas)
        cur: list[Tok] = []
        depth = 0
        for t in toks:
            if t.text == "{":
                depth += 1
            elif t.text == "}":
                depth -= 1
            if t.text == ";" and depth == 0:
                if cur:
                    stmts.append(Stmt(cur[0].text, tuple(cur), f.path, cur[0].line))
                cur = []
                continue
            cur.append(t)
        if cur:
            raise ModelError(
                "pragma statement does not end with ';'",
                SourceRef(f.path, cur[0].line, "//@ " + " ".join(t.text for t in cur)),
            )
    known = {
        "invalid-penalty",
        "episode-steps",
        "bounds",
        "observes",
        "choice",
        "bernoulli",
        "noop",
        "copy",
        "goal",
        "values",
        "object-types",
        "meta",
    }
    for s in stmts:
        if s.head not in known:
            raise ModelError(
                f"unknown pragma '{s.head}'",
                s.ref(),
                did_you_mean(s.head, known) or "known: " + ", ".join(sorted(known)),
            )
    return stmts


def _expect(s: Stmt, i: int, text: str) -> int:
    if i >= len(s.toks) or s.toks[i].text != text:
        got = s.toks[i].text if i < len(s.toks) else "the end"
        raise ModelError(f"expected '{text}' in the pragma, got {got}", s.ref())
    return i + 1


def _number(s: Stmt, i: int) -> tuple[float, int]:
    if i >= len(s.toks) or s.toks[i].kind != "num":
        raise ModelError("expected a number in the pragma", s.ref())
    return float(s.toks[i].text), i + 1


def episode_steps(stmts: list[Stmt]) -> int | None:
    """``//@ episode-steps = N;``: the episode's step limit when it is not the horizon."""
    for s in stmts:
        if s.head == "episode-steps":
            v, _ = _number(s, _expect(s, 1, "="))
            return int(v)
    return None


def invalid_penalty(stmts: list[Stmt]) -> float | None:
    for s in stmts:
        if s.head == "invalid-penalty":
            i = _expect(s, 1, "=")
            v, _ = _number(s, i)
            return v
    return None


def goal_reward(stmts: list[Stmt]) -> float | None:
    for s in stmts:
        if s.head == "goal":
            i = _expect(s, 1, "=")
            v, _ = _number(s, i)
            return v
    return None


def noop_name(stmts: list[Stmt]) -> str | None:
    for s in stmts:
        if s.head == "noop":
            _expect(s, 1, "=")
            return s.toks[2].text
    return None


def copies(stmts: list[Stmt]) -> dict[str, str]:
    """Interm fluents that only copy a state fluent's current value: copy -> state fluent."""
    out: dict[str, str] = {}
    for s in stmts:
        if s.head == "copy":
            _expect(s, 2, "=")
            out[s.toks[1].text] = s.toks[3].text
    return out


def values(stmts: list[Stmt]) -> dict[str, tuple[str, ...]]:
    """Enum value names as the model has them (the file spells them ``type-value``)."""
    out: dict[str, tuple[str, ...]] = {}
    for s in stmts:
        if s.head == "values":
            i = _expect(s, 2, "=")
            out[s.toks[1].text] = tuple(t.text for t in s.toks[i:] if t.text != ",")
    return out


def object_types(stmts: list[Stmt]) -> set[str]:
    """Object types the file declares as enums (so that pyRDDLGym accepts their literals)."""
    return {t.text for s in stmts if s.head == "object-types" for t in s.toks[1:] if t.text != ","}


def meta(stmts: list[Stmt]) -> dict[str, tuple[tuple[str, str], ...]]:
    """``meta ACTION "key" = "value";``: front-end facts kept on an action."""
    out: dict[str, list[tuple[str, str]]] = {}
    for s in stmts:
        if s.head == "meta":
            i = _expect(s, 3, "=")
            out.setdefault(s.toks[1].text, []).append(
                (s.toks[2].text.strip('"'), s.toks[i].text.strip('"'))
            )
    return {k: tuple(v) for k, v in out.items()}


def bounds(stmts: list[Stmt], fluent: str) -> tuple[int, int] | None:
    for s in stmts:
        if s.head == "bounds" and len(s.toks) > 1 and s.toks[1].text == fluent:
            i = _expect(s, 2, "=")
            lo, i = _number(s, i)
            i = _expect(s, i, "..")
            hi, _ = _number(s, i)
            return int(lo), int(hi)
    return None


def observes(stmts: list[Stmt]) -> dict[str, tuple[str, ...]]:
    out: dict[str, tuple[str, ...]] = {}
    for s in stmts:
        if s.head == "observes":
            name = s.toks[1].text
            i = _expect(s, 2, "=")
            out[name] = tuple(t.text for t in s.toks[i:] if t.text != ",")
    return out


def _value(model: Model, fluent: str, tok: Tok, s: Stmt) -> Value:
    f = model.fluents[fluent]
    t = tok.text
    if f.range == "bool":
        if t not in ("true", "false"):
            raise ModelError(f"'{fluent}' is bool: expected true or false, got {t}", s.ref())
        return t == "true"
    if f.range == "int":
        return int(float(t))
    if f.range == "real":
        return float(t)
    objs = model.types[f.range].objects
    name = t.lstrip("@$")
    if name not in objs:
        raise ModelError(f"'{t}' is not a value of '{f.range}'", s.ref(), did_you_mean(name, objs))
    return objs.index(name)


def _ground(model: Model, s: Stmt, i: int) -> tuple[str, tuple[str, ...], int]:
    """``fluent`` or ``fluent(a, b)`` at token i."""
    name = s.toks[i].text
    f = model.fluents.get(name)
    if f is None or f.kind != "state":
        raise ModelError(
            f"'{name}' is not a state fluent",
            s.ref(),
            did_you_mean(name, [n for n, g in model.fluents.items() if g.kind == "state"]),
        )
    i += 1
    args: list[str] = []
    if i < len(s.toks) and s.toks[i].text == "(":
        i += 1
        while s.toks[i].text != ")":
            if s.toks[i].text != ",":
                args.append(s.toks[i].text.lstrip("@$"))
            i += 1
        i += 1
    if len(args) != len(f.params):
        raise ModelError(f"'{name}' takes {len(f.params)} argument(s), got {len(args)}", s.ref())
    for a, t in zip(args, f.params, strict=True):
        if a not in model.types[t].objects:
            raise ModelError(
                f"'{a}' is not an object of type '{t}'",
                s.ref(),
                did_you_mean(a, model.types[t].objects),
            )
    return name, tuple(args), i


def initial_belief(
    stmts: list[Stmt], model: Model
) -> tuple[tuple[Choice, ...], tuple[BernoulliFact, ...]]:
    choices: list[Choice] = []
    bern: list[BernoulliFact] = []
    for s in stmts:
        try:
            _belief_stmt(s, model, choices, bern)
        except IndexError:
            raise ModelError("the pragma ends too early", s.ref()) from None
    return tuple(choices), tuple(bern)


def _belief_stmt(s: Stmt, model: Model, choices: list[Choice], bern: list[BernoulliFact]) -> None:
    if True:
        ref = s.ref()
        if s.head == "bernoulli":
            p, i = _number(s, 1)
            i = _expect(s, i, ":")
            name, args, _ = _ground(model, s, i)
            bern.append(BernoulliFact(name, args, p, ref))
        elif s.head == "choice":
            i = _expect(s, 1, "{")
            options: list[ChoiceOption] = []
            while s.toks[i].text != "}":
                w, i = _number(s, i)
                label = ""
                if s.toks[i].kind == "str":
                    label = s.toks[i].text[1:-1]
                    i += 1
                i = _expect(s, i, ":")
                assigns: list[Assignment] = []
                while s.toks[i].text != ";":
                    name, args, i = _ground(model, s, i)
                    i = _expect(s, i, "=")
                    assigns.append(Assignment(name, args, _value(model, name, s.toks[i], s), ref))
                    i += 1
                    if s.toks[i].text == ",":
                        i += 1
                i += 1
                options.append(ChoiceOption(w, tuple(assigns), label, ref))
            choices.append(Choice(tuple(options), ref))
