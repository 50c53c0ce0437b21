"""``check_model``: every fault of a model, each with the file and line it came from.

Readers already refuse what they cannot read; this checks what the model *means*: every fluent,
object, type and variable defined and used with the right arity and types, probabilities in
[0, 1] and summing to 1, a sane horizon and discount.
"""

from __future__ import annotations

from collections.abc import Callable

from rospomdp.errors import ModelCheckError, ModelError, SourceRef, did_you_mean
from rospomdp.model.expr import (
    OPS,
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
    to_text,
)
from rospomdp.model.pomdp import BASIC_RANGES, Assignment, FluentDef, Model

_EPS = 1e-9


class _Checker:
    def __init__(self, model: Model):
        self.m = model
        self.faults: list[ModelError] = []

    def fault(self, msg: str, src: SourceRef | None, hint: str | None = None) -> None:
        self.faults.append(ModelError(msg, src, hint))

    def type_of(self, e: Expr, scope: dict[str, str], where: SourceRef | None) -> str | None:
        """Check ``e`` in ``scope`` (variable -> type); return its object type if it has one."""
        return _CHECK[type(e)](self, e, scope, where, getattr(e, "src", None) or where)

    def children(
        self, e: Expr, scope: dict[str, str], where: SourceRef | None, src: SourceRef | None
    ) -> str | None:
        for c in e.children():
            self.type_of(c, scope, where)
        return None

    def var(
        self, e: Var, scope: dict[str, str], where: SourceRef | None, src: SourceRef | None
    ) -> str | None:
        if e.name not in scope:
            self.fault(f"variable '{e.name}' is not bound here", src, did_you_mean(e.name, scope))
            return None
        return scope[e.name]

    def obj(
        self, e: Obj, scope: dict[str, str], where: SourceRef | None, src: SourceRef | None
    ) -> str | None:
        t = self.m.types.get(e.type)
        if t is None:
            self.fault(f"unknown type '{e.type}'", src, did_you_mean(e.type, self.m.types))
        elif e.name not in t.objects:
            self.fault(
                f"'{e.name}' is not an object of type '{e.type}'",
                src,
                did_you_mean(e.name, t.objects),
            )
        return e.type

    def call(
        self,
        e: Fluent | Action,
        scope: dict[str, str],
        where: SourceRef | None,
        src: SourceRef | None,
    ) -> str | None:
        m = self.m
        table = m.fluents if isinstance(e, Fluent) else m.actions
        what = "fluent" if isinstance(e, Fluent) else "action"
        d = table.get(e.name)
        if d is None:
            self.fault(f"undefined {what} '{e.name}'", src, did_you_mean(e.name, table))
            for a in e.args:
                self.type_of(a, scope, where)
            return None
        params: tuple[str, ...] = (
            d.params if isinstance(d, FluentDef) else tuple(pt for _, pt in d.params)
        )
        if len(e.args) != len(params):
            self.fault(
                f"{what} '{e.name}' takes {len(params)} argument(s), "
                f"got {len(e.args)} in {to_text(e)}",
                src,
            )
        for a, want in zip(e.args, params, strict=False):
            got = self.type_of(a, scope, where)
            if got is not None and got != want:
                self.fault(
                    f"argument {to_text(a)} of {what} '{e.name}' has type '{got}', "
                    f"expected '{want}'",
                    src,
                )
        if isinstance(e, Fluent):
            rng = m.fluents[e.name].range
            return rng if rng in m.types else None
        return None

    def op(
        self, e: Op, scope: dict[str, str], where: SourceRef | None, src: SourceRef | None
    ) -> str | None:
        n = OPS.get(e.op, -1)
        if n == -1:
            self.fault(f"unknown operator '{e.op}'", src)
        elif n is not None and len(e.args) != n:
            self.fault(f"'{e.op}' takes {n} argument(s), got {len(e.args)}", src)
        types = [self.type_of(a, scope, where) for a in e.args]
        if e.op in ("==", "!=") and len(types) == 2 and None not in types and types[0] != types[1]:
            self.fault(f"comparing a '{types[0]}' with a '{types[1]}' in {to_text(e)}", src)
        return None

    def agg(
        self, e: Agg, scope: dict[str, str], where: SourceRef | None, src: SourceRef | None
    ) -> str | None:
        inner = dict(scope)
        for v, vt in e.vars:
            if vt not in self.m.types:
                self.fault(f"unknown type '{vt}' in {e.op}", src, did_you_mean(vt, self.m.types))
            inner[v] = vt
        self.type_of(e.body, inner, where)
        return None

    def bernoulli(
        self, e: Bernoulli, scope: dict[str, str], where: SourceRef | None, src: SourceRef | None
    ) -> str | None:
        if isinstance(e.p, Const) and not 0 <= float(e.p.value) <= 1:
            self.fault(f"probability {e.p.value} outside [0, 1] in {to_text(e)}", src)
        self.type_of(e.p, scope, where)
        return None

    def discrete(
        self, e: Discrete, scope: dict[str, str], where: SourceRef | None, src: SourceRef | None
    ) -> str | None:
        consts = [c.value for _, c in e.outcomes if isinstance(c, Const)]
        for value in consts:
            if not 0 <= float(value) <= 1:
                self.fault(f"probability {value} outside [0, 1] in {to_text(e)}", src)
        if len(consts) == len(e.outcomes) and abs(sum(float(p) for p in consts) - 1) > 1e-6:
            self.fault(f"probabilities sum to {sum(consts):g}, not 1, in {to_text(e)}", src)
        vtypes = {self.type_of(v, scope, where) for v, _ in e.outcomes}
        for _, p in e.outcomes:
            self.type_of(p, scope, where)
        return vtypes.pop() if len(vtypes) == 1 else None

    def assignment(self, a: Assignment, what: str) -> None:
        m = self.m
        f = m.fluents.get(a.fluent)
        if f is None:
            self.fault(
                f"{what}: undefined state variable '{a.fluent}'",
                a.src,
                did_you_mean(a.fluent, m.fluents),
            )
            return
        if len(a.args) != len(f.params):
            self.fault(
                f"{what}: '{a.fluent}' takes {len(f.params)} argument(s), got {len(a.args)}", a.src
            )
            return
        for o, t in zip(a.args, f.params, strict=True):
            if t in m.types and o not in m.types[t].objects:
                self.fault(
                    f"{what}: '{o}' is not an object of type '{t}' (argument of '{a.fluent}')",
                    a.src,
                    did_you_mean(o, m.types[t].objects),
                )

    def run(self) -> list[ModelError]:
        m = self.m
        for t in m.types.values():
            if len(set(t.objects)) != len(t.objects):
                self.fault(f"type '{t.name}' lists an object twice", t.src)
        for f in m.fluents.values():
            for pt in f.params:
                if pt not in m.types:
                    self.fault(
                        f"fluent '{f.name}': unknown parameter type '{pt}'",
                        f.src,
                        did_you_mean(pt, m.types),
                    )
            if f.range not in BASIC_RANGES and f.range not in m.types:
                self.fault(f"fluent '{f.name}': unknown range '{f.range}'", f.src)
            if f.kind in ("interm", "observ") and f.cpf is None:
                self.fault(f"{f.kind} fluent '{f.name}' has no defining expression", f.src)
            if f.cpf is not None:
                if len(f.cpf.vars) != len(f.params):
                    self.fault(
                        f"CPF of '{f.name}' binds {len(f.cpf.vars)} variable(s) for "
                        f"{len(f.params)} parameter(s)",
                        f.cpf.src or f.src,
                    )
                scope = dict(zip(f.cpf.vars, f.params, strict=False))
                self.type_of(f.cpf.expr, scope, f.cpf.src or f.src)
        for a in m.actions.values():
            for _, pt in a.params:
                if pt not in m.types:
                    self.fault(
                        f"action '{a.name}': unknown parameter type '{pt}'",
                        a.src,
                        did_you_mean(pt, m.types),
                    )
            self.type_of(a.precondition, dict(a.params), a.src)
            for o in a.observes or ():
                if o not in m.fluents or m.fluents[o].kind != "observ":
                    self.fault(
                        f"action '{a.name}' observes '{o}', which is not an observation fluent",
                        a.src,
                    )
        self.type_of(m.reward, {}, m.src)
        if m.goal is not None:
            self.type_of(m.goal.condition, {}, m.goal.src)
        if m.terminal is not None:
            self.type_of(m.terminal, {}, m.src)
        for key in m.nonfluent_values:
            nf = m.fluents.get(key[0])
            if nf is None or nf.kind != "nonfluent":
                self.fault(f"a value is given for '{key[0]}', which is not a constant", m.src)
        init = m.initial
        for fact in init.facts:
            self.assignment(fact, "initial state")
        for c in init.choices:
            total = 0.0
            for opt in c.options:
                if not 0 <= opt.weight <= 1:
                    self.fault(f"choice option weight {opt.weight:g} outside [0, 1]", opt.src)
                total += opt.weight
                for assigned in opt.assignments:
                    self.assignment(assigned, "initial choice")
            if abs(total - 1) > 1e-6:
                self.fault(f"choice option weights sum to {total:g}, expected 1", c.src)
        for b in init.bernoulli:
            self.assignment(Assignment(b.fluent, b.args, True, b.src), "initial Bernoulli fact")
            if not 0 <= b.p <= 1:
                self.fault(f"Bernoulli probability {b.p:g} outside [0, 1]", b.src)
        if not 0 < m.discount <= 1:
            self.fault(f"discount {m.discount:g} must be in (0, 1]", m.src)
        if m.horizon < 1:
            self.fault(f"horizon {m.horizon} must be at least 1", m.src)
        return self.faults


_CHECK: dict[type[Expr], Callable[..., str | None]] = by_node(
    "check",
    {
        Const: _Checker.children,
        Var: _Checker.var,
        Obj: _Checker.obj,
        Fluent: _Checker.call,
        Action: _Checker.call,
        Op: _Checker.op,
        If: _Checker.children,
        Agg: _Checker.agg,
        Bernoulli: _Checker.bernoulli,
        Discrete: _Checker.discrete,
        Normal: _Checker.children,
        Uniform: _Checker.children,
    },
)


def find_faults(model: Model) -> list[ModelError]:
    """Every fault of ``model`` (an empty list for a valid model)."""
    return _Checker(model).run()


def check_model(model: Model) -> None:
    """Raise ``ModelCheckError`` listing every fault, or return quietly."""
    faults = find_faults(model)
    if faults:
        raise ModelCheckError(faults)
