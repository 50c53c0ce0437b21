"""``read_rddl``: an RDDL domain + instance (parsed by pyRDDLGym) lowered into the one model.

pyRDDLGym parses and builds its lifted model (types, objects, defaults, CPFs); this module maps
that onto ``Model``: one action per step (each bool action fluent is an action schema, plus the
``noop``), action constraints split into per-schema preconditions, observ-fluents as the
observation, termination blocks as ``terminal``. What the model cannot express is refused with
file, line and the construct's text. See docs/rddl.md for the conventions.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import logging
import math
import re
import warnings
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

from rospomdp.errors import ModelError, SourceRef, did_you_mean
from rospomdp.io.rddl import pragmas as prag
from rospomdp.io.rddl.actions import (
    fix_action,
    mentions_action,
    mentions_state,
    one_point,
)
from rospomdp.io.rddl.initstate import lower_initial_state
from rospomdp.io.rddl.lower import Lowerer
from rospomdp.io.rddl.source import (
    RDDL_SUFFIXES,
    Block,
    RddlFile,
    find,
    load_file,
    matching_brace,
    strip_dollar_objects,
)
from rospomdp.model.expr import (
    FALSE,
    TRUE,
    Action,
    Agg,
    Const,
    Expr,
    Fluent,
    If,
    Obj,
    Op,
    Var,
    and_,
    or_,
    to_text,
)
from rospomdp.model.limits import Limits, check_limits, resolve
from rospomdp.model.pomdp import (
    CPF,
    ActionDef,
    Assignment,
    FluentDef,
    FluentKind,
    Goal,
    InitialBelief,
    Model,
    TypeDef,
    Value,
)
from rospomdp.model.rewrite import prime, rebuild, subst, transform
from rospomdp.model.simplify import partial_eval

log = logging.getLogger(__name__)

#: ``ActionDef.meta`` of the no-op (every action fluent false) read from RDDL.
NOOP_META = ("rddl", "noop")
KINDS: dict[str, FluentKind] = {
    "state-fluent": "state",
    "non-fluent": "nonfluent",
    "interm-fluent": "interm",
    "derived-fluent": "interm",
    "observ-fluent": "observ",
}
CONCURRENCY = ("one", "refuse")


@lru_cache(maxsize=1)
def _parser() -> Any:
    """pyRDDLGym's parser, built once per process (its table build takes ~0.4 s)."""
    from ply import yacc
    from pyRDDLGym.core.parser.parser import RDDLParser

    p = RDDLParser(lexer=None, verbose=False)
    with contextlib.redirect_stdout(io.StringIO()):
        p.build(debug=False, write_tables=False, errorlog=yacc.NullLogger())
    return p


@dataclass
class Sources:
    """The blocks one model is read from, and how lines of the joined text map back."""

    domain: Block
    instance: Block
    nonfluents: Block | None
    files: list[RddlFile]

    def blocks(self) -> list[Block]:
        return [b for b in (self.domain, self.nonfluents, self.instance) if b is not None]

    def joined(self) -> tuple[str, list[tuple[int, Block]]]:
        parts, segs, line = [], [], 1
        for b in self.blocks():
            segs.append((line, b))
            parts.append(b.text)
            line += b.text.count("\n") + 2
        return "\n\n".join(parts) + "\n", segs

    def where(self, joined_line: int, segs: list[tuple[int, Block]]) -> SourceRef:
        start, block = segs[0]
        for s, b in segs:
            if s <= joined_line:
                start, block = s, b
        line = block.first_line + joined_line - start
        return SourceRef(block.file.path, line, block.file.line_text(line))


# ---- finding the files ----------------------------------------------------------------------
def _rddl_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix in RDDL_SUFFIXES)


def _pick_instance(cands: list[Block], want: str | int | None, where: SourceRef) -> Block:
    if want is None:
        if len(cands) == 1:
            return cands[0]
        files = sorted((Path(b.file.path).name for b in cands), key=lambda n: (len(n), n))
        listing = ", ".join(files[:12]) + (", ..." if len(files) > 12 else "")
        if not cands:
            raise ModelError(
                "no RDDL instance block found",
                where,
                "an instance file says: instance NAME { domain = ...; ... }",
            )
        raise ModelError(
            f"{len(cands)} instances found ({listing})",
            where,
            "give the instance file itself as the path, or choose with "
            "instance=NAME, a file name or an IPPC number",
        )
    w = str(want)
    for b in cands:
        stem = Path(b.file.path).stem
        if w in (b.name, stem, Path(b.file.path).name, b.file.path) or (
            w.isdigit() and stem in (f"instance{w}", f"instance_{w}")
        ):
            return b
    p = Path(w)
    if p.is_file():
        found = [b for b in load_file(p).blocks if b.kind == "instance"]
        if found:
            return found[0]
    names = [b.name for b in cands] + [Path(b.file.path).stem for b in cands]
    raise ModelError(
        f"no instance '{w}'",
        where,
        did_you_mean(w, names) or "available: " + ", ".join(sorted(set(names))),
    )


def _ref_name(block: Block, key: str) -> tuple[str, SourceRef] | None:
    m = re.search(r"\b" + key + r"\s*=\s*([A-Za-z_][\w\-]*)\s*;", block.text)
    if m is None:
        return None
    off = block.start + m.start(1)
    return m.group(1), SourceRef(block.file.path, block.file.line_of(off), m.group(0))


def find_sources(path: str | Path, instance: str | int | None = None) -> Sources:
    """The domain, instance and non-fluents blocks for ``path`` (a file or a folder)."""
    p = Path(path)
    if not p.exists():
        raise ModelError("no such file or folder", SourceRef(str(p)))
    folder = p if p.is_dir() else p.parent
    files = [load_file(f) for f in _rddl_files(folder)] if p.is_dir() else []
    if p.is_file():
        main = load_file(p)
        files = [main] + [load_file(f) for f in _rddl_files(folder) if f.resolve() != p.resolve()]
        kinds = {b.kind for b in main.blocks}
        if not kinds:
            raise ModelError(
                "no RDDL domain, non-fluents or instance block in this file", SourceRef(str(p))
            )
        if "instance" in kinds and instance is None:
            instance = next(b.name for b in main.blocks if b.kind == "instance")
    blocks = [b for f in files for b in f.blocks]
    where = SourceRef(str(p))
    inst = _pick_instance([b for b in blocks if b.kind == "instance"], instance, where)
    dom_ref = _ref_name(inst, "domain")
    domains = [b for b in blocks if b.kind == "domain"]
    if dom_ref is None:
        raise ModelError("the instance does not name its domain", inst.ref(), "add: domain = NAME;")
    dom = [b for b in domains if b.name == dom_ref[0]]
    if not dom:
        raise ModelError(
            f"domain '{dom_ref[0]}' not found in {folder}",
            dom_ref[1],
            did_you_mean(dom_ref[0], [b.name for b in domains]),
        )
    nf = None
    nf_ref = _ref_name(inst, "non-fluents")
    if nf_ref is not None:
        nfs = [b for b in blocks if b.kind == "non-fluents" and b.name == nf_ref[0]]
        if not nfs:
            raise ModelError(
                f"non-fluents '{nf_ref[0]}' not found in {folder}",
                nf_ref[1],
                did_you_mean(nf_ref[0], [b.name for b in blocks if b.kind == "non-fluents"]),
            )
        nf = nfs[0]
    used = {id(b.file) for b in (dom[0], inst, nf) if b is not None}
    return Sources(dom[0], inst, nf, [f for f in files if id(f) in used])


# ---- parsing ---------------------------------------------------------------------------------
def _implicit_nonfluents(src: Sources) -> str:
    """A non-fluents block holding the instance's own ``objects``, for an instance that names
    no non-fluents block and has no ``non-fluents { ... }`` section (RDDL allows it; pyRDDLGym
    needs one). Appended after every real block, so line numbers stay those of the files."""
    inst = src.instance.text
    if src.nonfluents is not None or re.search(r"\bnon-fluents\s*[{=]", inst):
        return ""
    dom = _ref_name(src.instance, "domain")
    assert dom is not None  # find_sources checked it
    objects = ""
    m = re.search(r"\bobjects\s*\{", inst)
    if m:
        end = matching_brace(inst, m.end() - 1)
        if end is not None:
            objects = inst[m.start() : end] + ";"
    return f"\nnon-fluents {src.instance.name}_implicit_nf {{ domain = {dom[0]}; {objects} }}\n"


def _ast_depth(root: Any) -> int:
    """Nesting of pyRDDLGym ``Expression`` nodes below ``root``, walked without recursion."""
    from pyRDDLGym.core.parser.expr import Expression

    best = 0
    stack: list[tuple[Any, int]] = [(root, 0)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, Expression):
            d += 1
            best = max(best, d)
            node = node._expr
        if isinstance(node, list | tuple):
            stack.extend((c, d) for c in node)
    return best


def _check_ast_depth(ast: Any, src: Sources, limits: Limits) -> None:
    """Refuse an expression nested deeper than ``limits.max_depth`` before anything (pyRDDLGym's
    compiler or our lowering, both recursive) walks it."""
    dom = ast.domain
    items: list[tuple[str, Any, str]] = []
    cpfs = getattr(dom, "cpfs", None)
    for c in cpfs[1] if isinstance(cpfs, tuple) and len(cpfs) == 2 else ():
        name = c.pvar[1][0]
        items.append((f"the CPF of '{name}'", c.expr, re.escape(name) + r"\s*(\([^)]*\))?\s*="))
    items.append(("the reward", getattr(dom, "reward", None), r"\breward\s*="))
    for attr in ("preconds", "constraints", "invariants", "terminals"):
        for e in getattr(dom, attr, None) or ():
            items.append(
                (
                    f"a constraint ({attr})",
                    e,
                    r"\b(action-preconditions|"
                    r"state-action-constraints|state-invariants|termination)\s*\{",
                )
            )
    for what, e, pattern in items:
        d = _ast_depth(e)
        if d > limits.max_depth:
            where = find(src.files, r"(?<![\w\-])" + pattern, [src.domain]) or src.domain.ref()
            raise limits.exceeded(f"the nesting depth of {what}", d, "max_depth", where)


def _check_ast_sizes(ast: Any, src: Sources, limits: Limits) -> None:
    """Refuse groundings past the limits from the declarations alone, before pyRDDLGym's
    compiler enumerates every ground variable and allocates a tensor per fluent (it would take
    minutes and gigabytes)."""
    sizes: dict[str, int] = {}
    for name, parent in ast.domain.types:
        if isinstance(parent, list | tuple):
            sizes[name] = len(parent)
    for block in (ast.non_fluents, ast.instance):
        for name, objs in getattr(block, "objects", None) or ():
            sizes[name] = len(objs)
    counts: dict[str, int] = {}
    for pv in ast.domain.pvariables:
        n = math.prod(sizes.get(t, 0) for t in pv.param_types or ())
        kind = "action" if pv.fluent_type == "action-fluent" else pv.fluent_type
        counts[kind] = counts.get(kind, 0) + n
        limit_name = "max_ground_actions" if kind == "action" else "max_ground_fluents"
        if counts[kind] > getattr(limits, limit_name):
            what = (
                "the number of ground actions"
                if kind == "action"
                else f"the number of ground {kind}s"
            )
            where = find(
                src.files,
                r"(?<![\w\-])" + re.escape(pv.name) + r"\s*(\([^)]*\))?\s*:",
                [src.domain],
            )
            raise limits.exceeded(
                f"{what} (with {n:,} of '{pv.name}')",
                counts[kind],
                limit_name,
                where or src.domain.ref(),
            )


#: RDDL words a misspelling is most likely meant to be (for "did you mean")
RDDL_WORDS = tuple(
    """
    domain instance non-fluents types pvariables cpfs cdfs reward objects init-state horizon
    discount max-nondef-actions termination action-preconditions state-invariants
    state-action-constraints requirements state-fluent non-fluent action-fluent interm-fluent
    observ-fluent derived-fluent default level bool int real object true false if then else
    switch case otherwise exists_ forall_ sum_ prod_ min_ max_ Bernoulli Discrete
    UnnormDiscrete KronDelta DiracDelta Normal Uniform pos-inf neg-inf
    """.split()
)


def _declared_names(src: Sources) -> list[str]:
    """Names declared in the domain text (pvariables, types), found without parsing."""
    text = src.domain.text
    return sorted(set(re.findall(r"([A-Za-z_][\w\-]*)\s*(?:\([^)]*\))?\s*:\s*[{]", text)))


def _refuse_illegal_characters(
    caught: list[warnings.WarningMessage], src: Sources, segs: list[tuple[int, Block]]
) -> None:
    """pyRDDLGym's lexer skips an illegal character with a warning; we refuse it, at its line."""
    for w in caught:
        m = re.search(r"illegal character (.) at line (\d+)", str(w.message))
        if m:
            raise ModelError(
                f"RDDL syntax error: illegal character '{m.group(1)}'",
                src.where(int(m.group(2)), segs),
                "remove it (RDDL names are letters, digits, '_' and '-')",
            )


def _syntax_hint(reason: str, names: list[str]) -> str:
    """A hint for pyRDDLGym's one-line reason: did-you-mean for the word it stumbled on."""
    m = re.search(r"(?:keyword|symbol or keyword): (.+?)\.?$", reason)
    word = m.group(1) if m else ""
    if "reserved keyword" in reason:
        return f"'{word}' is an RDDL keyword and cannot stand here; check the line above too"
    close = did_you_mean(word, [w for w in (*RDDL_WORDS, *names) if w != word]) if word else None
    if close:
        return close
    if "parenthesis" in reason:
        return "check that every (, [ and { on and before this line is closed"
    return "check this line and the one before (a missing ';' or brace is common)"


def parse_sources(src: Sources, limits: Limits | None = None) -> Any:
    """pyRDDLGym's ``RDDLLiftedModel`` of the sources; its errors become ``ModelError``."""
    from pyRDDLGym.core.compiler.model import RDDLLiftedModel
    from pyRDDLGym.core.debug.exception import RDDLParseError

    for b in src.blocks():
        m = re.search(r"\$\s*[A-Za-z_][\w\-]*\s*\[", b.text)
        if m:
            at = b.start + m.start()
            raise ModelError(
                "external Python functions ($name[...]) are not supported",
                SourceRef(b.file.path, b.file.line_of(at), b.file.line_text(b.file.line_of(at))),
            )
    text, segs = src.joined()
    text = strip_dollar_objects(text) + _implicit_nonfluents(src)
    parser = _parser()
    out = io.StringIO()
    names = _declared_names(src)
    caught: list[warnings.WarningMessage] = []
    try:
        with contextlib.redirect_stdout(out), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            parser.lexer._lexer.lineno = 1
            ast = parser.parse(text)
    except RDDLParseError as e:
        _refuse_illegal_characters(caught, src, segs)
        msg = str(e)
        m = re.search(r"line (\d+)", msg)
        where = src.where(int(m.group(1)), segs) if m else src.domain.ref()
        reason = msg.strip().splitlines()[-1] if msg.strip() else "syntax error"
        raise ModelError(
            f"RDDL syntax error: {reason}", where, _syntax_hint(reason, names)
        ) from None
    except Exception as e:  # pyRDDLGym's grammar actions fail in their own ways (EOF, KeyError)
        _refuse_illegal_characters(caught, src, segs)
        raise ModelError(
            f"RDDL syntax error: pyRDDLGym cannot parse this ({type(e).__name__}: {e})",
            src.instance.ref(),
            "each file needs complete domain, instance (and non-fluents) blocks; "
            "docs/rddl.md has a minimal model to compare with",
        ) from None
    _refuse_illegal_characters(caught, src, segs)
    _check_ast_sizes(ast, src, resolve(limits))
    _check_ast_depth(ast, src, resolve(limits))
    try:
        with contextlib.redirect_stdout(out):
            model = RDDLLiftedModel(ast)
    except (RecursionError, MemoryError):
        raise
    except Exception as e:  # pyRDDLGym's checks raise SyntaxError, ValueError, KeyError, ...
        msg = " ".join(str(e).split())
        # pyRDDLGym names constructs as <name> and unknown values as ['value', ...]
        listed = [
            v
            for group in re.findall(r"\[([^\[\]]*)\]", msg)
            for v in re.findall(r"'([^']+)'", group)
        ]
        named = re.findall(r"<([^<>]+)>", msg)
        quoted = [*listed, *named]
        ref: SourceRef | None = None
        # a bad value is most likely in the instance; a construct in the domain
        for n, blocks in [(n, src.blocks()[::-1]) for n in listed] + [
            (n, src.blocks()) for n in named
        ]:
            ref = find(src.files, r"\b" + re.escape(n.rstrip("'")) + r"\b", blocks)
            if ref:
                break
        objects = [
            o
            for block in (ast.non_fluents, ast.instance)
            for _, objs in getattr(block, "objects", None) or ()
            for o in objs
        ]
        words = [*names, *objects, *RDDL_WORDS]
        hint = next(
            (
                h
                for n in (q.rstrip("'") for q in quoted)
                if n not in words and (h := did_you_mean(n, words))
            ),
            None,
        )
        raise ModelError(
            f"pyRDDLGym rejects the model: {msg}",
            ref or src.domain.ref(),
            hint or "docs/rddl.md lists what each block may hold",
        ) from None
    if out.getvalue().strip():
        log.info("pyRDDLGym: %s", out.getvalue().strip())
    return model


# ---- lowering -------------------------------------------------------------------------------
class _Reader:
    def __init__(self, src: Sources, rddl: Any, *, concurrency: str, invalid_penalty: float | None):
        self.src = src
        self.r = rddl
        self.concurrency = concurrency
        self.penalty_opt = invalid_penalty
        self.pragmas = prag.parse_all(src.files)
        self.dom_blocks = [src.domain]

    # -- locations --------------------------------------------------------------------------
    def locate(self, pattern: str, blocks: list[Block] | None = None) -> SourceRef | None:
        return find(self.src.files, pattern, blocks or self.src.blocks())

    def decl(self, name: str) -> SourceRef:
        """Where a pvariable is declared."""
        return self.locate(
            r"(?<![\w\-])" + re.escape(name) + r"\s*(\([^)]*\))?\s*:\s*\{", self.dom_blocks
        ) or self.src.domain.ref(name)

    def cpf_ref(self, name: str) -> SourceRef:
        return self.locate(
            r"(?<![\w\-])" + re.escape(name) + r"\s*(\([^)]*\))?\s*=(?!=)", self.dom_blocks
        ) or self.decl(name.rstrip("'"))

    def lowerer(self, where: SourceRef, blocks: list[Block] | None = None) -> Lowerer:
        def loc(pattern: str) -> SourceRef | None:
            # search near ``where`` first (same file, from its line on), then everywhere
            f = next((f for f in self.src.files if f.path == where.file), None)
            if f is not None and where.line is not None:
                start = f._line_starts[where.line - 1]
                m = re.compile(pattern).search(f.clean, start)
                if m:
                    from rospomdp.io.rddl.source import snippet

                    return SourceRef(f.path, f.line_of(m.start()), snippet(f.clean, m.start()))
            return self.locate(pattern, blocks)

        return Lowerer(self.r, loc, where)

    # -- values -----------------------------------------------------------------------------
    def value(self, rng: str, v: Any, where: SourceRef) -> Value:
        if v is None:
            return False if rng == "bool" else 0.0 if rng == "real" else 0
        if rng == "bool":
            return bool(v)
        if rng == "int":
            return int(v)
        if rng == "real":
            return float(v)
        t = self.types.get(rng)
        name = str(v).lstrip("@$")
        if t is None or name not in t.objects:
            raise ModelError(
                f"'{v}' is not a value of '{rng}'",
                where,
                did_you_mean(name, t.objects if t else ()),
            )
        return t.objects.index(name)

    # -- the model ---------------------------------------------------------------------------
    def read(self) -> Model:
        r = self.r
        self.types = self.read_types()
        levels = self.levels()
        fluents: dict[str, FluentDef] = {}
        action_fluents: list[str] = []
        for name, vkind in r.variable_types.items():
            if vkind == "next-state-fluent":
                continue
            rng = r.variable_ranges[name]
            params = tuple(r.variable_params[name])
            src = self.decl(name)
            if vkind == "action-fluent":
                if rng != "bool":
                    raise ModelError(
                        f"action fluent '{name}' has range '{rng}'; only bool "
                        "action fluents are supported",
                        src,
                        "model each value as its own bool action fluent",
                    )
                action_fluents.append(name)
                continue
            kind = KINDS.get(vkind)
            if kind is None:
                raise ModelError(f"fluents of kind '{vkind}' are not supported", src)
            if kind in ("state", "observ") and rng == "real":
                raise ModelError(
                    f"real-valued {vkind} '{name}' is not supported",
                    src,
                    "the model's states and observations are discrete: use bool, int or an enum",
                )
            for t in params:
                if t not in self.types:
                    raise ModelError(
                        f"unknown type '{t}' for '{name}'", src, did_you_mean(t, self.types)
                    )
            default = self.value(rng, r.variable_defaults.get(name), src)
            cpf = None
            key = name + "'" if kind == "state" else name
            if key in r.cpfs:
                objects, expr = r.cpfs[key]
                where = self.cpf_ref(key)
                ir = self.lowerer(where).lower(expr)
                vars_ = tuple(v for v, _ in objects)
                identity = Fluent(name, tuple(Var(v) for v in vars_))
                if not (kind == "state" and ir == identity):
                    cpf = CPF(vars_, ir, where)
            fluents[name] = FluentDef(
                name,
                params,
                kind,
                rng,
                default,
                cpf,  # type: ignore[arg-type]
                prag.bounds(self.pragmas, name),
                levels.get(name, 1),
                src,
            )
        nf_values = self.nonfluent_values(fluents)
        reward = self.lowerer(
            self.locate(r"\breward\s*=", self.dom_blocks) or self.src.domain.ref()
        ).lower(r.reward)
        terms = [
            self.lowerer(
                self.locate(r"\btermination\s*\{", self.dom_blocks) or self.src.domain.ref()
            ).lower(t)
            for t in r.terminations
        ]
        goal = self.read_goal(terms, reward)
        if goal is not None:
            terms = terms[:-1]
            assert isinstance(reward, Op)  # read_goal checked the shape
            reward = reward.args[0] if len(reward.args) == 2 else Op("+", reward.args[:-1])
        terminal = or_(*terms) if terms else None
        base = Model(
            name=self.src.instance.name,
            types=self.types,
            fluents=fluents,
            actions={},
            reward=reward,
            initial=InitialBelief(),
            nonfluent_values=nf_values,
            terminal=terminal,
            goal=goal,
            horizon=int(r.horizon),
            discount=float(r.discount),
            sources=tuple(f.path for f in self.src.files),
            src=self.src.domain.ref(),
        )
        self.check_concurrency()
        actions = self.read_actions(base, action_fluents)
        penalty = self.penalty_opt
        if penalty is None:
            penalty = prag.invalid_penalty(self.pragmas)
        model = replace(
            base,
            actions=actions,
            initial=self.read_initial(base),
            invalid_penalty=base.invalid_penalty if penalty is None else penalty,
            episode_steps=prag.episode_steps(self.pragmas),
        )
        self.check_invariants(model)
        model = _rename_values(model, prag.values(self.pragmas), self.pragmas)
        return _drop_copies(model, prag.copies(self.pragmas))

    def read_goal(self, terms: list[Expr], reward: Expr) -> Goal | None:
        """The ``//@ goal = G`` pragma: last termination + last reward term ``if (goal') ...``."""
        g = prag.goal_reward(self.pragmas)
        if g is None:
            return None
        ref = next(s.ref() for s in self.pragmas if s.head == "goal")
        if not terms:
            raise ModelError("pragma goal: the domain has no termination block", ref)
        cond = terms[-1]
        last = reward.args[-1] if isinstance(reward, Op) and reward.op == "+" else None
        want = If(_primed(self.r, cond), Const(float(g)), Const(0.0))
        if last is None or _canon(last) != _canon(want):
            raise ModelError(f"pragma goal: the reward must end with + {to_text(want)}", ref)
        return Goal(cond, float(g), ref)

    def read_types(self) -> dict[str, TypeDef]:
        r = self.r
        types: dict[str, TypeDef] = {}
        for name, parent in r.ast.domain.types:
            src = self.locate(r"(?<![\w\-])" + re.escape(name) + r"\s*:", self.dom_blocks)
            if isinstance(parent, list | tuple):
                types[name] = TypeDef(name, tuple(v.lstrip("@") for v in parent), True, src)
                continue
            if parent != "object":
                raise ModelError(
                    f"type '{name}' is a subtype of '{parent}'; only subtypes of "
                    "'object' and enums are supported",
                    src,
                )
            objs = tuple(r.type_to_objects.get(name, ()))
            types[name] = TypeDef(name, objs, name in r.enum_types, src)
        for name in prag.object_types(self.pragmas):
            if name not in types:
                raise ModelError(
                    f"pragma object-types: no type '{name}'",
                    self.src.domain.ref(),
                    did_you_mean(name, types),
                )
            types[name] = replace(types[name], enum=False)
        return types

    def levels(self) -> dict[str, int]:
        from pyRDDLGym.core.compiler.levels import RDDLLevelAnalysis

        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                lv = RDDLLevelAnalysis(self.r).compute_levels()
        except (SyntaxError, ValueError, NotImplementedError) as e:
            # e.g. a reward reading an observ-fluent (the ROS-POMDP converter writes that):
            # RDDL forbids it, our step semantics define it (observations are sampled first)
            msg = " ".join(str(e).split())
            names = re.findall(r"<([^<>]+)>", msg)
            ref = (
                self.cpf_ref(names[0])
                if names and names[0] != "reward"
                else self.locate(r"\breward\s*=", self.dom_blocks)
            )
            log.warning(
                "%s: %s (accepted: rospomdp evaluates interm fluents by level, then "
                "next state, observations, reward)",
                ref or self.src.domain.ref(),
                msg,
            )
            return self.declared_levels()
        except (RecursionError, MemoryError):
            raise
        except Exception as e:  # anything else from pyRDDLGym is its failure on this model
            raise ModelError(
                f"pyRDDLGym's level analysis fails on this model: {type(e).__name__}: {e}",
                self.src.domain.ref(),
                "check the cpfs block: every interm and next-state fluent needs one CPF",
            ) from None
        return {
            n: k + 1
            for k, names in lv.items()
            for n in names
            if self.r.variable_types.get(n) in ("interm-fluent", "derived-fluent")
        }

    def declared_levels(self) -> dict[str, int]:
        out = {}
        for pv in self.r.ast.domain.pvariables:
            lv = getattr(pv, "level", None)
            if pv.fluent_type in ("interm-fluent", "derived-fluent"):
                out[pv.name] = int(lv) if isinstance(lv, int) else 1
        return out

    def nonfluent_values(
        self, fluents: dict[str, FluentDef]
    ) -> dict[tuple[str, tuple[int, ...]], Value]:
        r = self.r
        out: dict[tuple[str, tuple[int, ...]], Value] = {}
        for name, vals in r.non_fluents.items():
            f = fluents[name]
            src = (
                self.locate(
                    r"(?<![\w\-])" + re.escape(name) + r"\b",
                    [self.src.nonfluents] if self.src.nonfluents else None,
                )
                or f.src
            )
            combos = list(itertools.product(*(range(len(self.types[t].objects)) for t in f.params)))
            seq = vals if isinstance(vals, list | tuple) else [vals]
            if not f.params:
                seq = [vals]
            for args, v in zip(combos, seq, strict=True):
                value = self.value(f.range, v, src)  # type: ignore[arg-type]
                if value != f.default:
                    out[(name, args)] = value
        return out

    def check_concurrency(self) -> None:
        n = getattr(self.r.ast.instance, "max_nondef_actions", "pos-inf")
        if n != "pos-inf" and int(n) <= 1:
            return
        ref = self.locate(r"\bmax-nondef-actions\b", [self.src.instance]) or self.src.instance.ref()
        if self.concurrency == "refuse":
            raise ModelError(
                f"max-nondef-actions = {n}: concurrent actions are not supported",
                ref,
                "pass concurrency='one' to plan one action per step",
            )
        log.warning(
            "%s: max-nondef-actions = %s, but rospomdp plans one action per step "
            "(the no-op or one action fluent true)",
            ref,
            n,
        )

    def read_actions(self, base: Model, names: list[str]) -> dict[str, ActionDef]:
        r = self.r
        blocks = self.dom_blocks
        cons: list[tuple[Expr, SourceRef]] = []
        for e in r.preconditions:
            ref = self.locate(r"\baction-preconditions\s*\{", blocks) or self.src.domain.ref()
            cons.append((self.lowerer(ref).lower(e), ref))
        self.invariants: list[tuple[Expr, SourceRef]] = []
        for e in getattr(r.ast.domain, "constraints", []) or []:
            ref = self.locate(r"\bstate-action-constraints\s*\{", blocks) or self.src.domain.ref()
            ir = self.lowerer(ref).lower(e)
            (cons if mentions_action(ir) else self.invariants).append((ir, ref))
        for e in r.invariants:
            ref = self.locate(r"\bstate-invariants\s*\{", blocks) or self.src.domain.ref()
            self.invariants.append((self.lowerer(ref).lower(e), ref))
        observes = prag.observes(self.pragmas)
        metas = prag.meta(self.pragmas)
        actions: dict[str, ActionDef] = {}
        for name in names:
            types = tuple(r.variable_params[name])
            named = _forall_names(cons, name, len(types))
            fresh = tuple(Var(f"?__p{i}") for i in range(len(types)))
            pre = and_(*(one_point(fix_action(c, name, fresh)) for c, _ in cons))
            pre = partial_eval(pre, base, {})
            bound = {v for n in pre.walk() if isinstance(n, Agg) for v, _ in n.vars}
            if named is None or bound & set(named):
                used = {n.name for e, _ in cons for n in e.walk() if isinstance(n, Var)}
                named = []
                for t in types:
                    v, k = f"?{t}", 2
                    while v in used or v in bound or v in named:
                        v, k = f"?{t}{k}", k + 1
                    named.append(v)
            for fv, v in zip(fresh, named, strict=True):
                pre = subst(pre, {fv.name: Var(v)})
            params = list(zip(named, types, strict=True))
            actions[name] = ActionDef(
                name,
                tuple(params),
                pre,
                observes.get(name),
                metas.get(name, ()),
                src=self.decl(name),
            )
        noop = and_(*(fix_action(c, None, ()) for c, _ in cons))
        noop = partial_eval(noop, base, {})
        if noop != FALSE:
            nname = prag.noop_name(self.pragmas) or "noop"
            while nname in actions or nname in base.fluents:
                nname += "_"
            where = self.src.domain.ref("the no-op (every action fluent false)")
            actions[nname] = ActionDef(
                nname, (), noop, observes.get(nname), meta=(NOOP_META,), src=where
            )
        return actions

    def check_invariants(self, model: Model) -> None:
        nonfl = {n for n, f in model.fluents.items() if f.kind == "nonfluent"}
        for e, ref in self.invariants:
            if mentions_state(e, nonfl):
                log.info(
                    "%s: state invariant %s is not enforced (rospomdp assumes the domain keeps it)",
                    ref,
                    to_text(e),
                )
                continue
            if partial_eval(e, model, {}) == FALSE:
                raise ModelError(f"the instance violates the constraint {to_text(e)}", ref)

    def read_initial(self, base: Model) -> InitialBelief:
        facts: list[Assignment] = []
        inst = self.src.instance
        for (name, args), value in getattr(self.r.ast.instance, "init_state", None) or []:
            args = tuple(a.lstrip("@$") for a in (args or ()))
            ref = self.locate(r"(?<![\w\-])" + re.escape(name) + r"\b", [inst]) or inst.ref()
            f = base.fluents.get(name)
            if f is None or f.kind != "state":
                raise ModelError(
                    f"init-state assigns '{name}', which is not a state fluent",
                    ref,
                    did_you_mean(name, [n for n, g in base.fluents.items() if g.kind == "state"]),
                )
            facts.append(Assignment(name, args, self.value(f.range, value, ref), ref))
        choices, bern = prag.initial_belief(self.pragmas, base)
        return InitialBelief(tuple(facts), choices, bern)


def _primed(r: Any, e: Expr) -> Expr:
    """``e`` with its state fluents primed (a condition on s' as RDDL writes it)."""
    return prime(e, lambda x: r.variable_types.get(x.name) == "state-fluent")


def _canon(e: Expr) -> Expr:
    """Numbers as floats, so ``10`` and ``10.0`` compare equal."""
    if isinstance(e, Const) and not isinstance(e.value, bool):
        return Const(float(e.value))
    return rebuild(e, _canon)


def _forall_names(cons: list[tuple[Expr, SourceRef]], action: str, n: int) -> list[str] | None:
    """Parameter names of ``forall_{?a, ?b} [action(?a, ?b) => ...]`` if a constraint has it."""
    for e, _ in cons:
        if isinstance(e, Agg) and e.op == "forall" and isinstance(e.body, Op) and e.body.op == "=>":
            head = e.body.args[0]
            names = [v for v, _ in e.vars]
            if (
                isinstance(head, Action)
                and head.name == action
                and len(names) == n
                and head.args == tuple(Var(v) for v in names)
            ):
                return names
    return None


def _rename_values(model: Model, values: dict[str, tuple[str, ...]], stmts: list) -> Model:
    """Apply ``//@ values T = a, b;``: enum T's values get these names (same order)."""
    if not values:
        return model
    types = dict(model.types)
    maps: dict[str, dict[str, str]] = {}
    for t, names in values.items():
        td = types.get(t)
        ref = next((s.ref() for s in stmts if s.head == "values" and s.toks[1].text == t), None)
        if td is None or len(names) != len(td.objects):
            raise ModelError(
                f"pragma values {t}: needs a type with {len(names)} values",
                ref,
                did_you_mean(t, types) if td is None else None,
            )
        maps[t] = dict(zip(td.objects, names, strict=True))
        types[t] = replace(td, objects=names)

    def sub(e: Expr) -> Expr:
        return transform(e, lambda x: rename(x) if isinstance(x, Obj) else None)

    def rename(x: Obj) -> Expr | None:
        if x.type in maps:
            return Obj(x.type, maps[x.type].get(x.name, x.name), x.src)
        return None

    fluents = {
        n: (replace(f, cpf=replace(f.cpf, expr=sub(f.cpf.expr))) if f.cpf else f)
        for n, f in model.fluents.items()
    }
    actions = {n: replace(a, precondition=sub(a.precondition)) for n, a in model.actions.items()}
    goal = None if model.goal is None else replace(model.goal, condition=sub(model.goal.condition))
    return replace(
        model,
        types=types,
        fluents=fluents,
        actions=actions,
        reward=sub(model.reward),
        goal=goal,
        terminal=None if model.terminal is None else sub(model.terminal),
    )


def _drop_copies(model: Model, copies: dict[str, str]) -> Model:
    """Replace each ``//@ copy`` interm by the state fluent it copies, and drop it."""
    if not copies:
        return model
    for c, sf in copies.items():
        f, g = model.fluents.get(c), model.fluents.get(sf)
        if f is None or g is None or f.kind != "interm" or g.kind != "state":
            raise ModelError(
                f"pragma copy {c} = {sf}: needs an interm and a state fluent", model.src
            )

    def copy(x: Expr) -> Expr | None:
        if isinstance(x, Fluent) and x.name in copies:
            return Fluent(copies[x.name], tuple(sub(a) for a in x.args), False, x.src)
        return None

    def sub(e: Expr) -> Expr:
        return transform(e, copy)

    fluents = {}
    for n, f in model.fluents.items():
        if n in copies:
            continue
        if f.cpf is not None:
            f = replace(f, cpf=replace(f.cpf, expr=sub(f.cpf.expr)))
        fluents[n] = f
    actions = {n: replace(a, precondition=sub(a.precondition)) for n, a in model.actions.items()}
    return replace(
        model,
        fluents=fluents,
        actions=actions,
        reward=sub(model.reward),
        terminal=None if model.terminal is None else sub(model.terminal),
    )


def read_rddl(
    path: str | Path,
    instance: str | int | None = None,
    *,
    initial_state: str | Path | bool | None = None,
    concurrency: str = "one",
    invalid_penalty: float | None = None,
    limits: Limits | None = None,
) -> Model:
    """Read an RDDL domain + instance into a ``Model``.

    ``path``: a .rddl file (instance, domain, or both) or a folder of .rddl/.rddl2 files;
    ``instance``: which instance (block name, file name, path, or IPPC number) when several;
    ``initial_state``: a ROS-POMDP initial-state domain+instance (file or folder) whose one
    step samples the start state (found automatically in an ``*init*`` sub-folder of the
    model's folder; False: do not look);
    ``concurrency``: 'one' plans one action per step even if max-nondef-actions > 1 (a
    logged warning), 'refuse' raises; ``invalid_penalty`` overrides the pragma/default;
    ``limits`` bound nesting and grounded sizes (default ``Limits.from_env()``).
    """
    limits = resolve(limits)
    if concurrency not in CONCURRENCY:
        raise ModelError(f"concurrency must be one of {CONCURRENCY}, got {concurrency!r}")
    src = find_sources(path, instance)
    rddl = parse_sources(src, limits)
    model = _Reader(src, rddl, concurrency=concurrency, invalid_penalty=invalid_penalty).read()
    if initial_state is False:
        init_path = None
    elif initial_state is None or initial_state is True:
        init_path = _init_folder(Path(path))
    else:
        init_path = Path(initial_state)
    if init_path is not None:
        init = read_rddl(init_path, initial_state=False, limits=limits)
        model = lower_initial_state(model, init, init_path)
    check_limits(model, limits)
    return model


def _init_folder(p: Path) -> Path | None:
    """A ROS-POMDP initial-state sub-folder (name containing 'init') of the model's folder."""
    if not p.is_dir():
        p = p.parent
    if not p.is_dir():
        return None
    subs = [
        d for d in sorted(p.iterdir()) if d.is_dir() and "init" in d.name.lower() and _rddl_files(d)
    ]
    return subs[0] if subs else None


__all__ = ["read_rddl", "find_sources", "parse_sources", "TRUE"]
