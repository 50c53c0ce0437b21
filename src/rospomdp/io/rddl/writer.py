"""``write_rddl``: any model as an RDDL domain + instance that pyRDDLGym parses.

The rendering is lifted (schemas stay schemas). Model semantics are kept exactly:

* each action schema is a bool action fluent, one true per step (``max-nondef-actions = 1``);
  a precondition becomes ``forall_{params} [a(params) => pre]`` in ``action-preconditions``;
  a model without a no-op forbids "no action" with ``exists a1 | exists a2 | ...``;
* the goal pays once and ends the episode: ``reward = R + if (goal') then G else 0`` and
  ``termination { goal; }`` (pyRDDLGym checks termination on the new state);
* observation CPFs that read the current state (RDDL allows only next-state reads) read an
  interm copy ``f-now``, declared with a ``//@ copy`` pragma so reading back restores ``f``;
* what plain RDDL cannot hold (invalid-action penalty, int bounds, the probabilistic initial
  belief, per-action observation sets) goes into ``//@`` pragmas (see ``pragmas``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rospomdp.errors import ModelError
from rospomdp.model.expr import (
    FALSE,
    TRUE,
    Action,
    Agg,
    Bernoulli,
    Const,
    Discrete,
    Expr,
    Fluent,
    If,
    Normal,
    Obj,
    Op,
    Uniform,
    Var,
    by_node,
    is_stochastic,
    or_,
    to_text,
)
from rospomdp.model.pomdp import ActionDef, Assignment, FluentDef, Model, Value
from rospomdp.model.rewrite import prime, transform

NOOP_META = ("rddl", "noop")
#: pyRDDLGym's identifier: a letter, then letters, digits, '-', '_', not ending in '-'/'_'
_IDENT = re.compile(r"^[A-Za-z](?:[A-Za-z0-9_\-]*[A-Za-z0-9])?$")
RESERVED = {
    "true",
    "false",
    "if",
    "then",
    "else",
    "switch",
    "case",
    "default",
    "otherwise",
    "forall",
    "exists",
    "sum",
    "prod",
    "min",
    "max",
    "avg",
    "object",
    "int",
    "real",
    "bool",
    "domain",
    "instance",
    "types",
    "pvariables",
    "cpfs",
    "reward",
    "horizon",
    "discount",
    "objects",
    "level",
    "KronDelta",
    "DiracDelta",
    "Bernoulli",
    "Discrete",
    "Normal",
    "Uniform",
    "pos-inf",
    "neg-inf",
    "terminate-when",
    "termination",
    "requirements",
    "non-fluents",
    "init-state",
}
INFIX = {
    "=>": "=>",
    "<=>": "<=>",
    "==": "==",
    "!=": "~=",
    "<": "<",
    "<=": "<=",
    ">": ">",
    ">=": ">=",
    "-": "-",
    "/": "/",
}
NARY = {"and": " ^ ", "or": " | ", "+": " + ", "*": " * "}
FUNC = (
    "min",
    "max",
    "abs",
    "sgn",
    "floor",
    "ceil",
    "round",
    "exp",
    "ln",
    "sqrt",
    "pow",
    "mod",
    "div",
)


def _ident(name: str, what: str) -> str:
    if not _IDENT.match(name) or name in RESERVED:
        raise ModelError(
            f"{what} '{name}' is not a valid RDDL identifier",
            hint="RDDL names are letters, digits, '_' and '-', starting with a "
            "letter, ending with a letter or digit, and not a keyword",
        )
    return name


def _num(v: Value) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v) if v >= 0 else f"({v})"
    if math.isnan(v) or math.isinf(v):
        raise ModelError(f"the value {v} cannot be written in RDDL")
    s = repr(float(v))
    if "e" in s or "E" in s:
        s = f"{v:.25f}".rstrip("0")
        s = s + "0" if s.endswith(".") else s
    return s if v >= 0 else f"({s})"


def literal_types(model: Model) -> set[str]:
    """Object types named by a literal somewhere (``near(r, $office)``): pyRDDLGym's simulator
    accepts literals only of enum types, so these are written as enums."""
    exprs = [model.reward, *(a.precondition for a in model.actions.values())]
    exprs += [f.cpf.expr for f in model.fluents.values() if f.cpf is not None]
    exprs += [e for e in (model.terminal, model.goal.condition if model.goal else None) if e]
    return {
        n.type
        for e in exprs
        for n in e.walk()
        if isinstance(n, Obj) and n.type in model.types and not model.types[n.type].enum
    }


def enum_renames(model: Model, as_enum: set[str]) -> dict[str, dict[str, str]]:
    """Enum values shared with another type, renamed ``type-value`` (pyRDDLGym needs every
    object and enum value name to belong to one type): type -> {value: written name}."""
    count: dict[str, int] = {}
    for t in model.types.values():
        for o in t.objects:
            count[o] = count.get(o, 0) + 1
    out: dict[str, dict[str, str]] = {}
    for t in model.types.values():
        if t.enum or t.name in as_enum:
            ren = {o: f"{t.name}-{o}" for o in t.objects if count[o] > 1}
            if ren:
                out[t.name] = ren
    return out


class _Renderer:
    def __init__(self, model: Model):
        self.m = model
        self.as_enum = literal_types(model)
        self.renames = enum_renames(model, self.as_enum)

    def is_enum(self, type_name: str) -> bool:
        t = self.m.types.get(type_name)
        return t is not None and (t.enum or type_name in self.as_enum)

    def arg_names(self, types: tuple[str, ...], args: tuple) -> list[str]:  # type: ignore[type-arg]
        """Object names of a ground fluent's arguments (indices or names) as written."""
        out = []
        for t, a in zip(types, args, strict=True):
            name = self.m.types[t].objects[a] if isinstance(a, int) else a
            out.append(self.enum_name(t, name))
        return out

    def enum_name(self, type_name: str, value: str) -> str:
        return self.renames.get(type_name, {}).get(value, value)

    def obj(self, e: Obj) -> str:
        return ("@" + self.enum_name(e.type, e.name)) if self.is_enum(e.type) else e.name

    def value(self, f: FluentDef, v: Value) -> str:
        if f.range in self.m.types:
            t = self.m.types[f.range]
            name = t.objects[int(v)]
            return "@" + self.enum_name(t.name, name) if self.is_enum(t.name) else name
        return _num(v).strip("()")  # a literal in a declaration: no parentheses

    def __call__(self, e: Expr) -> str:
        return _RENDER[type(e)](self, e)

    def call(self, e: Fluent | Action) -> str:
        name = e.name + ("'" if isinstance(e, Fluent) and e.primed else "")
        return f"{name}({', '.join(self(a) for a in e.args)})" if e.args else name

    def op(self, e: Op) -> str:
        r = self
        if e.op == "not":
            return f"~({r(e.args[0])})"
        if e.op == "neg":
            return f"-({r(e.args[0])})"
        if e.op in NARY:
            return "(" + NARY[e.op].join(r(a) for a in e.args) + ")"
        if e.op in INFIX:
            return f"({r(e.args[0])} {INFIX[e.op]} {r(e.args[1])})"
        if e.op in FUNC:
            return f"{e.op}[{', '.join(r(a) for a in e.args)}]"
        raise ModelError(f"operator '{e.op}' has no RDDL form", getattr(e, "src", None))

    def agg(self, e: Agg) -> str:
        if not e.vars:
            return self(e.body)
        vs = ", ".join(f"{self(Var(v))} : {t}" for v, t in e.vars)
        return f"({e.op}_{{{vs}}} [{self(e.body)}])"

    def discrete(self, e: Discrete) -> str:
        r = self
        vals = [v for v, _ in e.outcomes]
        objs = [v for v in vals if isinstance(v, Obj)]
        if len(objs) == len(vals):
            t = objs[0].type
            # pyRDDLGym wants every value of the enum listed: the others get 0
            have = {v.name for v in objs}
            extra = [(Obj(t, o), Const(0.0)) for o in self.m.types[t].objects if o not in have]
            cases = ", ".join(f"{r(v)} : {r(p)}" for v, p in (*e.outcomes, *extra))
            return f"Discrete({t}, {cases})"
        if all(isinstance(v, Const) and isinstance(v.value, bool) for v in vals):
            p_true = [p for v, p in e.outcomes if v == TRUE]
            p = p_true[0] if len(p_true) == 1 else Op("+", tuple(p_true)) if p_true else Const(0.0)
            return f"Bernoulli({r(p)})"
        raise ModelError(
            f"Discrete over non-enum values has no RDDL form: {to_text(e)}",
            e.src,
            "use an enum type for the values",
        )


_RENDER: dict[type[Expr], Callable[[_Renderer, Any], str]] = by_node(
    "rddl writer",
    {
        Const: lambda r, e: _num(e.value),
        Var: lambda r, e: e.name if e.name.startswith("?") else "?" + e.name,
        Obj: _Renderer.obj,
        Fluent: _Renderer.call,
        Action: _Renderer.call,
        Op: _Renderer.op,
        If: lambda r, e: f"(if ({r(e.cond)}) then ({r(e.then)}) else ({r(e.else_)}))",
        Agg: _Renderer.agg,
        Bernoulli: lambda r, e: f"Bernoulli({r(e.p)})",
        Discrete: _Renderer.discrete,
        Normal: lambda r, e: f"Normal({r(e.mean)}, {r(e.var)})",
        Uniform: lambda r, e: f"Uniform({r(e.low)}, {r(e.high)})",
    },
)


def _prime(model: Model, e: Expr) -> Expr:
    """A condition on s' written with next-state fluents (state fluents primed)."""

    def is_state(x: Fluent) -> bool:
        d = model.fluents.get(x.name)
        if d is not None and d.kind in ("interm", "observ"):
            raise ModelError(
                f"a goal or terminal condition reading {d.kind} fluent "
                f"'{x.name}' cannot be written as RDDL",
                x.src,
            )
        return d is not None and d.kind == "state"

    return prime(e, is_state)


def _check_kinds(model: Model, e: Expr, allowed: set[str], what: str) -> None:
    for n in e.walk():
        if isinstance(n, Fluent):
            d = model.fluents.get(n.name)
            kind = (
                "next-state"
                if d is not None and d.kind == "state" and n.primed
                else d.kind
                if d is not None
                else "?"
            )
            if kind not in allowed:
                raise ModelError(
                    f"{what} reads {kind} fluent '{n.name}', which RDDL does not allow there",
                    getattr(n, "src", None),
                )


def render(model: Model) -> tuple[str, str]:
    """The domain text and the instance text (non-fluents block included)."""
    m = model
    r = _Renderer(m)
    name = re.sub(r"[^A-Za-z0-9_]", "_", m.name) or "model"
    if not name[0].isalpha():
        name = "m_" + name
    noop, acts = _check_names(m)
    copies, obs_cpfs = _observation_copies(m)
    for f in m.fluents_of("interm"):
        if f.cpf is not None:
            _check_kinds(m, f.cpf.expr, {"state", "interm", "nonfluent"}, f"interm '{f.name}'")
    _check_kinds(m, m.reward, {"state", "next-state", "interm", "nonfluent"}, "the reward")
    DL: list[str] = [
        f"// RDDL written by rospomdp from model '{m.name}' (content {m.content_hash})",
        f"domain {name} {{",
    ]
    DL += _types_and_pvariables(m, r, acts, copies)
    DL += _cpfs(m, r, copies, obs_cpfs)
    DL += _reward_and_termination(m, r)
    DL += _preconditions(m, r, acts, noop)
    DL.append("}")
    IL = _instance(m, r, name)
    IL.append("")
    IL.append("// rospomdp pragmas (read by rospomdp, comments to every other RDDL tool)")
    IL.extend("//@ " + p for p in _pragmas(m, r, noop, copies))
    return "\n".join(DL) + "\n", "\n".join(IL) + "\n"


def _check_names(m: Model) -> tuple[list[ActionDef], list[ActionDef]]:
    """Refuse names RDDL cannot hold; the no-op schemas and the other schemas."""
    for tname in m.types:
        _ident(tname, "type")
    for td in m.types.values():
        for o in td.objects:
            _ident(o, f"object of '{td.name}'")
    for fname in m.fluents:
        _ident(fname, "fluent")
    noop = [a for a in m.actions.values() if NOOP_META in a.meta]
    acts = [a for a in m.actions.values() if NOOP_META not in a.meta]
    for a in acts:
        _ident(a.name, "action")
        if a.name in m.fluents:
            raise ModelError(
                f"action '{a.name}' has the name of a fluent; RDDL needs distinct names", a.src
            )
    return noop, acts


def _observation_copies(m: Model) -> tuple[dict[str, str], dict[str, Expr]]:
    """Observation CPFs may read s only through interm copies: (state fluent -> its copy,
    observation fluent -> its CPF reading the copies)."""
    copies: dict[str, str] = {}
    taken = set(m.fluents) | set(m.actions)

    def now(x: Expr) -> Expr | None:
        if isinstance(x, Fluent) and not x.primed:
            d = m.fluents.get(x.name)
            if d is not None and d.kind == "state":
                if x.name not in copies:
                    c = x.name + "-now"
                    while c in taken:
                        c += "_"
                    copies[x.name] = c
                    taken.add(c)
                return Fluent(copies[x.name], tuple(transform(a, now) for a in x.args))
        return None

    obs_cpfs = {}
    for f in m.fluents_of("observ"):
        assert f.cpf is not None
        obs_cpfs[f.name] = transform(f.cpf.expr, now)
    return copies, obs_cpfs


def _sig(fname: str, params: tuple[str, ...]) -> str:
    return f"{fname}({', '.join(params)})" if params else fname


_KIND_WORD = {
    "state": "state-fluent",
    "nonfluent": "non-fluent",
    "interm": "interm-fluent",
    "observ": "observ-fluent",
}


def _types_and_pvariables(
    m: Model, r: _Renderer, acts: list[ActionDef], copies: dict[str, str]
) -> list[str]:
    reqs = ["reward-deterministic"] if not is_stochastic(m.reward) else []
    if m.fluents_of("observ"):
        reqs.append("partially-observed")
    if m.fluents_of("interm"):
        reqs.append("intermediate-nodes")
    DL = [f"  requirements = {{ {', '.join(reqs)} }};"] if reqs else []
    DL.append("  types {")
    for t in m.types.values():
        if r.is_enum(t.name):
            vals = ", ".join("@" + r.enum_name(t.name, o) for o in t.objects)
            DL.append(f"    {t.name} : {{{vals}}};")
        else:
            DL.append(f"    {t.name} : object;")
    DL.append("  };")
    DL.append("  pvariables {")
    for f in m.fluents.values():
        if f.kind in ("state", "nonfluent"):
            DL.append(
                f"    {_sig(f.name, f.params)} : {{ {_KIND_WORD[f.kind]}, {f.range}, "
                f"default = {r.value(f, f.default)} }};"
            )
        elif f.kind == "interm":
            DL.append(
                f"    {_sig(f.name, f.params)} : {{ interm-fluent, {f.range}, "
                f"level = {max(1, f.level)} }};"
            )
        else:
            DL.append(f"    {_sig(f.name, f.params)} : {{ observ-fluent, {f.range} }};")
    for sf, c in copies.items():
        d = m.fluents[sf]
        DL.append(f"    {_sig(c, d.params)} : {{ interm-fluent, {d.range}, level = 1 }};")
    for a in acts:
        DL.append(
            f"    {_sig(a.name, tuple(t for _, t in a.params))} : "
            "{ action-fluent, bool, default = false };"
        )
    DL.append("  };")
    return DL


def _cpfs(m: Model, r: _Renderer, copies: dict[str, str], obs_cpfs: dict[str, Expr]) -> list[str]:
    def lhs(fname: str, vars_: tuple[str, ...], primed: bool) -> str:
        n = fname + ("'" if primed else "")
        return f"{n}({', '.join(r(Var(v)) for v in vars_)})" if vars_ else n

    def unchanged(fname: str, target: str, primed: bool) -> str:
        vs = tuple(f"?x{i + 1}" for i in range(len(m.fluents[fname].params)))
        return f"    {lhs(target, vs, primed)} = {r(Fluent(fname, tuple(Var(v) for v in vs)))};"

    DL = ["  cpfs {"]
    for f in m.fluents.values():
        if f.kind == "nonfluent":
            continue
        if f.kind == "state" and f.cpf is None:
            DL.append(unchanged(f.name, f.name, True))
            continue
        assert f.cpf is not None
        body = obs_cpfs[f.name] if f.kind == "observ" else f.cpf.expr
        DL.append(f"    {lhs(f.name, f.cpf.vars, f.kind == 'state')} = {r(body)};")
    for sf, c in copies.items():
        DL.append(unchanged(sf, c, False))
    DL.append("  };")
    return DL


def _reward_and_termination(m: Model, r: _Renderer) -> list[str]:
    reward = m.reward
    if m.goal is not None:
        reward = Op(
            "+", (reward, If(_prime(m, m.goal.condition), Const(float(m.goal.reward)), Const(0.0)))
        )
    DL = [f"  reward = {r(reward)};"]
    terms = [e for e in (m.terminal, m.goal.condition if m.goal else None) if e is not None]
    if terms:
        _prime(m, or_(*terms))  # refuses interm/observ reads
        DL.append("  termination {")
        DL.extend(f"    {r(t)};" for t in terms)
        DL.append("  };")
    return DL


def _preconditions(
    m: Model, r: _Renderer, acts: list[ActionDef], noop: list[ActionDef]
) -> list[str]:
    pres: list[str] = []
    for a in acts:
        if a.precondition == TRUE:
            continue
        call = r(Action(a.name, tuple(Var(v) for v, _ in a.params)))
        body = f"({call} => {r(a.precondition)})"
        if a.params:
            decl = ", ".join(f"{r(Var(v))} : {t}" for v, t in a.params)
            body = f"forall_{{{decl}}} [{body}]"
        pres.append(body)
    some_action = [
        f"(exists_{{{', '.join(f'{r(Var(v))} : {t}' for v, t in a.params)}}} "
        f"[{r(Action(a.name, tuple(Var(v) for v, _ in a.params)))}])"
        if a.params
        else a.name
        for a in acts
    ]
    if not noop:
        if not acts:
            raise ModelError("the model has no action", m.src)
        pres.append("(" + " | ".join(some_action) + ")")
    elif noop[0].precondition != TRUE:
        if noop[0].precondition == FALSE:
            pres.append("(" + " | ".join(some_action) + ")")
        else:
            pres.append("(" + " | ".join(some_action + [r(noop[0].precondition)]) + ")")
    if not pres:
        return []
    return ["  action-preconditions {", *(f"    {p};" for p in pres), "  };"]


def _instance(m: Model, r: _Renderer, name: str) -> list[str]:
    inst = name + "_inst"
    nf = name + "_nf"
    IL: list[str] = [f"non-fluents {nf} {{", f"  domain = {name};"]
    obj_types = [t for t in m.types.values() if not r.is_enum(t.name) and t.objects]
    if obj_types:
        IL.append("  objects {")
        IL.extend(f"    {t.name} : {{{', '.join(t.objects)}}};" for t in obj_types)
        IL.append("  };")
    nfv = sorted(m.nonfluent_values.items())
    if nfv:
        IL.append("  non-fluents {")
        for (fname, args), v in nfv:
            f = m.fluents[fname]
            names = r.arg_names(f.params, args)
            IL.append(f"    {_sig(fname, tuple(names))} = {r.value(f, v)};")
        IL.append("  };")
    IL.append("}")
    IL.append("")
    IL.append(f"instance {inst} {{")
    IL.append(f"  domain = {name};")
    IL.append(f"  non-fluents = {nf};")
    if m.initial.facts:
        IL.append("  init-state {")
        for fact in m.initial.facts:
            IL.append(f"    {_assign(m, r, fact)};")
        IL.append("  };")
    IL.append("  max-nondef-actions = 1;")
    IL.append(f"  horizon = {m.horizon};")
    IL.append(f"  discount = {_num(float(m.discount))};")
    IL.append("}")
    return IL


def _pragmas(m: Model, r: _Renderer, noop: list[ActionDef], copies: dict[str, str]) -> list[str]:
    """What plain RDDL cannot hold, as ``//@`` pragma bodies (see ``pragmas``)."""
    P: list[str] = [f"invalid-penalty = {_num(float(m.invalid_penalty)).strip('()')};"]
    if m.episode_steps is not None:
        P.append(f"episode-steps = {int(m.episode_steps)};")
    if m.goal is not None:  # the last termination and the last reward term are the goal
        P.append(f"goal = {_num(float(m.goal.reward)).strip('()')};")
    if noop and noop[0].name != "noop":
        P.append(f"noop = {noop[0].name};")
    P.extend(
        f"bounds {f.name} = {f.bounds[0]} .. {f.bounds[1]};"
        for f in m.fluents.values()
        if f.bounds is not None
    )
    P.extend(f"copy {c} = {sf};" for sf, c in copies.items())
    P.extend(f"values {tname} = {', '.join(m.types[tname].objects)};" for tname in r.renames)
    if r.as_enum:
        P.append(f"object-types {', '.join(sorted(r.as_enum))};")
    for a in m.actions.values():
        for key, val in a.meta:
            if (key, val) != NOOP_META and '"' not in key + val:
                P.append(f'meta {a.name} "{key}" = "{val}";')
    P.extend(
        f"observes {a.name} = {', '.join(a.observes)};"
        for a in m.actions.values()
        if a.observes is not None
    )
    for ch in m.initial.choices:
        P.append("choice {")
        for opt in ch.options:
            label = f' "{opt.label}"' if opt.label and '"' not in opt.label else ""
            body = ", ".join(_assign(m, r, a) for a in opt.assignments)
            P.append(f"  {_num(float(opt.weight))}{label} : {body};")
        P.append("};")
    for b in m.initial.bernoulli:
        params = m.fluents[b.fluent].params
        g = f"{b.fluent}({', '.join(r.arg_names(params, b.args))})" if b.args else b.fluent
        P.append(f"bernoulli {_num(float(b.p))} : {g};")
    return P


def _assign(m: Model, r: _Renderer, a: Assignment) -> str:
    f = m.fluents[a.fluent]
    g = f"{a.fluent}({', '.join(r.arg_names(f.params, a.args))})" if a.args else a.fluent
    return f"{g} = {r.value(f, a.value)}"


def write_rddl(model: Model, outdir: str | Path) -> tuple[Path, Path]:
    """Write ``domain.rddl`` and ``instance.rddl`` into ``outdir``; return their paths."""
    dom, inst = render(model)
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    dp, ip = out / "domain.rddl", out / "instance.rddl"
    dp.write_text(dom, encoding="utf-8")
    ip.write_text(inst, encoding="utf-8")
    return dp, ip
