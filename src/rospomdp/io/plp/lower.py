"""Lower a folder of PLP documents + its Environment file into the one model.

Semantics (those of the original ROS-POMDP translator, with its bugs fixed; see ``io/plp/README.md``):

* each Achieve/Observe/Maintain/Detect PLP is an action schema; its precondition is the AND of its
  preconditions; every execution costs ``action_cost``;
* ``success_<plp>`` is an intermediate Bernoulli (Observe: 1 - failure_to_observe), false when
  another action runs; effects gated by ``effecting_upon`` read it;
* ``obsrv_<plp>`` is the action's observation: Achieve ``failure``/``success``; Observe
  ``failure`` (when the observation fails) or ``observed_true``/``observed_false``, correct with
  probability ``probability_given_observed_value`` in both directions (symmetric noise);
* Maintain: success establishes the maintained and success termination conditions, failure a
  failure mode's condition, ``obsrv_<plp>`` like Achieve; Detect: ``detected`` with
  ``success_prob_given_condition`` (true and false positives), else ``not_detected``;
* every state variable gets one next-state CPF collecting all PLP effects on it as an if/else
  chain ending in its old value (as PLP-Converter does);
* the goal pays ``goal_reward`` once and ends the episode; an invalid action (precondition false
  in the true state) leaves the state, observes ``invalid`` and pays the invalid penalty.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rospomdp.errors import ModelError, SourceRef, did_you_mean
from rospomdp.io.plp.doc import (
    AchieveDoc,
    AssignEffect,
    BernoulliCond,
    ChoiceDoc,
    Cond,
    CondEffect,
    DetectDoc,
    Document,
    Effect,
    EnvDoc,
    ForallEffect,
    FormulaCond,
    GlueDoc,
    JunctionCond,
    MaintainDoc,
    NotCond,
    ObserveDoc,
    Param,
    PLPDoc,
    PredCond,
    PredEffect,
    ProbSpec,
    QuantCond,
    ValueAssign,
    read_document,
)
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
    Obj,
    Op,
    Var,
    and_,
    not_,
    or_,
)
from rospomdp.model.limits import Limits, check_limits, resolve
from rospomdp.model.pomdp import (
    CPF,
    ActionDef,
    Assignment,
    BernoulliFact,
    Choice,
    ChoiceOption,
    FluentDef,
    Goal,
    GroundKey,
    InitialBelief,
    Model,
    TypeDef,
    Value,
)
from rospomdp.model.rewrite import prime, subst

#: PLP horizons are planning depths; an episode runs up to this many steps.
PLP_EPISODE_STEPS = 100

log = logging.getLogger(__name__)

#: The original Solver's default ``illegal_action_penalty`` (as a reward).
DEFAULT_INVALID_PENALTY = -400.0

ACHIEVE_OBS = ("failure", "success")
OBSERVE_OBS = ("failure", "observed_false", "observed_true")
DETECT_OBS = ("not_detected", "detected")


# ----------------------------------------------------------------------------- helpers


def exists(vars_: list[tuple[str, str]] | tuple[tuple[str, str], ...], body: Expr) -> Expr:
    return Agg("exists", tuple(vars_), body) if vars_ and body != FALSE else body


@dataclass
class Rule:
    """One effect of one action on one state variable: ``fluent(args) := value`` when
    ``action(params) ^ gate ^ cond`` (``qvars``: extra variables, e.g. of a forall_effect)."""

    action: str
    fluent: str
    args: tuple[Expr, ...]
    value: bool
    upon: str
    cond: Expr
    qvars: tuple[tuple[str, str], ...]
    src: SourceRef


@dataclass
class Scope:
    """Variables visible while lowering one construct: name -> type (None = not yet known)."""

    vars: dict[str, str | None]
    #: collect unknown ?x as free variables with inferred types (goal conditions)
    free: dict[str, str] | None = None
    #: variables the action-named idiom left unbound (arguments by name that match nothing)
    ignored: set[str] = field(default_factory=set)
    #: variable substitutions from the action-named idiom
    sub: dict[str, str] = field(default_factory=dict)
    what: str = ""


class Lowerer:
    def __init__(self, env: EnvDoc, plps: Sequence[PLPDoc]):
        self.env = env
        self.plps = plps
        self.types: dict[str, TypeDef] = {}
        self.obj_types: dict[str, list[str]] = {}
        self.fluents: dict[str, FluentDef] = {}
        self.decl_src: dict[str, SourceRef] = {}
        self.plp_names = {p.name for p in plps}
        #: what the user should know about how the files were read (shown by ``check``)
        self.notes: list[str] = []

    # -- environment ---------------------------------------------------------------------
    def lower_types(self) -> None:
        for t in self.env.types:
            if t.type == "object":
                raise ModelError(
                    "the type name 'object' is reserved", t.src, "pick another name, e.g. 'obj'"
                )
            if t.type in self.types:
                raise ModelError(f"type '{t.type}' is declared twice", t.src)
            names = []
            for name, src in t.objects:
                if name in names:
                    raise ModelError(f"object '{name}' is listed twice in type '{t.type}'", src)
                names.append(name)
                self.obj_types.setdefault(name, []).append(t.type)
            self.types[t.type] = TypeDef(t.type, tuple(names), src=t.src)

    def lower_state_variables(self) -> None:
        for d in self.env.state_variables:
            if d.name in self.fluents:
                raise ModelError(f"state variable '{d.name}' is declared twice", d.src)
            if d.type != "boolean":
                raise ModelError(
                    f"state variable '{d.name}' has type '{d.type}': only boolean state "
                    "variables are supported",
                    d.src,
                    'declare it with type="boolean"',
                )
            for t in d.param_types:
                if t not in self.types:
                    raise ModelError(
                        f"state variable '{d.name}': undefined parameter type '{t}' (declare "
                        "it in <objects_declaration>)",
                        d.src,
                        did_you_mean(t, self.types),
                    )
            default = False
            if d.default is not None:
                default = self._bool_text(d.default, d.src, f"default of '{d.name}'")
            self.fluents[d.name] = FluentDef(
                d.name,
                d.param_types,
                "nonfluent" if d.is_constant else "state",
                "bool",
                default,
                src=d.src,
            )
        if self.env.intermediate_variables:
            iv = self.env.intermediate_variables[0]
            raise ModelError(
                f"intermediate variable '{iv.name}': the PLP dialect gives intermediate "
                "variables no defining expression, so they cannot be modelled",
                iv.src,
                "remove it, or write the model in RDDL where interm-fluents have CPFs",
            )

    @staticmethod
    def _bool_text(text: str, src: SourceRef, what: str) -> bool:
        t = text.strip().lower()
        if t not in ("true", "false"):
            raise ModelError(f"{what}: value {text!r} is not 'true' or 'false'", src)
        return t == "true"

    def _ground_args(self, a: ValueAssign) -> tuple[int, ...]:
        f = self._fluent(a.var, a.src)
        if len(a.args) != len(f.params):
            raise ModelError(
                f"'{a.var}' takes {len(f.params)} argument(s), got {len(a.args)}", a.src
            )
        out = []
        for i, (o, t) in enumerate(zip(a.args, f.params, strict=True)):
            name = o[1:] if o.startswith("$") else o
            if name not in self.types[t].objects:
                other = self.obj_types.get(name)
                if other:
                    raise ModelError(
                        f"argument {i + 1} of '{a.var}' is '{name}', an object of type "
                        f"'{other[0]}', but '{a.var}' expects a '{t}' there",
                        a.src,
                        did_you_mean(name, self.types[t].objects),
                    )
                raise ModelError(
                    f"undefined object '{name}' (argument {i + 1} of '{a.var}', a '{t}')",
                    a.src,
                    did_you_mean(name, self.types[t].objects),
                )
            out.append(self.types[t].index(name))
        return tuple(out)

    def _fluent(self, name: str, src: SourceRef) -> FluentDef:
        f = self.fluents.get(name)
        if f is None:
            raise ModelError(
                f"undefined state variable '{name}'", src, did_you_mean(name, self.fluents)
            )
        return f

    def lower_constants(self) -> dict[GroundKey, Value]:
        out: dict[GroundKey, Value] = {}
        for a in self.env.constants:
            f = self._fluent(a.var, a.src)
            if f.kind != "nonfluent":
                raise ModelError(
                    f"'{a.var}' is not a constant (is_constant=\"false\"): give its value in "
                    "<initial_state>, not in <assign_constants_values>",
                    a.src,
                )
            if a.bernoulli_p is not None:
                raise ModelError("a constant cannot be random (probability_type)", a.src)
            out[(a.var, self._ground_args(a))] = self._bool_text(a.value, a.src, a.var)
        return out

    def _assignment(self, a: ValueAssign, where: str) -> Assignment:
        f = self._fluent(a.var, a.src)
        if f.kind == "nonfluent":
            raise ModelError(
                f"'{a.var}' is a constant (is_constant=\"true\"): give its value in "
                f"<assign_constants_values>, not in {where}",
                a.src,
            )
        self._ground_args(a)
        args = tuple(o[1:] if o.startswith("$") else o for o in a.args)
        return Assignment(a.var, args, self._bool_text(a.value, a.src, a.var), a.src)

    def lower_initial(self) -> InitialBelief:
        facts: list[Assignment] = []
        choices: list[Choice] = []
        bern: list[BernoulliFact] = []
        for item in self.env.initial:
            if isinstance(item, ChoiceDoc):
                opts = []
                for i, (o, w) in enumerate(zip(item.options, item.weights(), strict=True)):
                    for a in o.assigns:
                        if a.bernoulli_p is not None:
                            raise ModelError(
                                "a Bernoulli fact inside a <choice> option is not supported",
                                a.src,
                                "move it out of the <choice>",
                            )
                    opts.append(
                        ChoiceOption(
                            w,
                            tuple(self._assignment(a, "<initial_state>") for a in o.assigns),
                            f"option {i + 1}",
                            o.src,
                        )
                    )
                choices.append(Choice(tuple(opts), item.src))
            elif item.bernoulli_p is not None:
                fact = self._assignment(item, "<initial_state>")
                p = item.bernoulli_p if fact.value else 1.0 - item.bernoulli_p
                bern.append(BernoulliFact(fact.fluent, fact.args, p, item.src))
            else:
                facts.append(self._assignment(item, "<initial_state>"))
        return InitialBelief(tuple(facts), tuple(choices), tuple(bern))

    # -- conditions --------------------------------------------------------------------------
    def arg(self, text: str, want: str, sc: Scope, src: SourceRef, pos: str) -> Expr:
        """One predicate argument: ``?var`` (typed by scope) or ``$object`` of type ``want``."""
        if text.startswith("?"):
            name = sc.sub.get(text, text)
            if name in sc.ignored:
                raise ModelError(
                    f"{pos} is {text}, which is not bound: it is not an execution parameter "
                    f"of {sc.what} and the action-named condition does not bind it",
                    src,
                    did_you_mean(text, [v for v in sc.vars if v]),
                )
            if name in sc.vars:
                have = sc.vars[name]
                if have is None:
                    sc.vars[name] = want
                elif have != want:
                    raise ModelError(
                        f"{pos} is {text}, of type '{have}', but a '{want}' is expected there", src
                    )
                return Var(name)
            if sc.free is not None:
                have = sc.free.setdefault(name, want)
                if have != want:
                    raise ModelError(f"{pos}: {text} is used as a '{have}' and as a '{want}'", src)
                return Var(name)
            raise ModelError(
                f"{pos} is {text}, which is not a parameter of {sc.what}",
                src,
                did_you_mean(text, [v for v in sc.vars if v]),
            )
        if not text:
            raise ModelError(f"{pos} is empty: expected ?variable or $object", src)
        name = text[1:] if text.startswith("$") else text
        if name in self.types[want].objects:
            return Obj(want, name)
        other = self.obj_types.get(name)
        if other:
            raise ModelError(
                f"{pos} is ${name}, an object of type '{other[0]}', but a "
                f"'{want}' is expected there",
                src,
                did_you_mean(name, self.types[want].objects),
            )
        raise ModelError(
            f"{pos}: undefined object '{name}' (expected ?variable or $object of type '{want}')",
            src,
            did_you_mean(name, self.types[want].objects),
        )

    def pred(self, name: str, args: tuple[str, ...], sc: Scope, src: SourceRef) -> Fluent:
        f = self._fluent(name, src)
        if len(args) != len(f.params):
            raise ModelError(
                f"'{name}' takes {len(f.params)} argument(s) "
                f"({', '.join(f.params)}), got {len(args)}",
                src,
            )
        return Fluent(
            name,
            tuple(
                self.arg(a, t, sc, src, f"argument {i + 1} of '{name}'")
                for i, (a, t) in enumerate(zip(args, f.params, strict=True))
            ),
        )

    def cond(self, c: Cond, sc: Scope, where: str) -> Expr:
        if isinstance(c, PredCond):
            return self.pred(c.name, c.args, sc, c.src)
        if isinstance(c, NotCond):
            return not_(self.cond(c.body, sc, where))
        if isinstance(c, JunctionCond):
            items = [self.cond(x, sc, where) for x in c.items]
            return and_(*items) if c.op == "and" else or_(*items)
        if isinstance(c, QuantCond):
            names = [p if p.startswith("?") or not p else "?" + p for p in c.params]
            names = [p for p in names if p]
            if not names:  # the converter's dummy <param name=""/>
                return self.cond(c.body, sc, where)
            saved = {n: sc.vars[n] for n in names if n in sc.vars}
            for n in names:
                sc.vars[n] = None
            body = self.cond(c.body, sc, where)
            qvars = []
            for n in names:
                t = sc.vars.pop(n)
                if t is None:
                    raise ModelError(
                        f"cannot tell the type of {n}: it is not used as an "
                        "argument of a state variable",
                        c.src,
                    )
                qvars.append((n, t))
            sc.vars.update(saved)
            return Agg(c.op, tuple(qvars), body)
        if isinstance(c, FormulaCond):
            raise ModelError(
                f'<formula_condition key_description="{c.key}"> in {where} cannot be '
                "modelled: its free-text expression is not a state variable",
                c.src,
                "declare a boolean state variable in the environment file and test it with "
                "<predicate_condition>",
            )
        if isinstance(c, BernoulliCond):
            if where.startswith("the effects"):
                return Bernoulli(Const(c.p))
            raise ModelError(
                f"<bernoulli_sample_condition> is only allowed in effect "
                f"conditions, not in {where}",
                c.src,
                "use conditional_probability for random success",
            )
        raise ModelError(f"unsupported condition in {where}", getattr(c, "src", None))

    # -- actions ---------------------------------------------------------------------------
    def params(self, p: PLPDoc) -> tuple[tuple[str, str], ...]:
        out: list[tuple[str, str]] = []
        for prm in p.execution_parameters:
            if not prm.name.startswith("?"):
                raise ModelError(
                    f"execution parameter '{prm.name}': names of action parameters start with '?'",
                    prm.src,
                    f'write name="?{prm.name}"',
                )
            if len(prm.fields) != 1:
                raise ModelError(
                    f"execution parameter {prm.name} needs exactly one "
                    '<field value="TYPE"/> naming its type',
                    prm.src,
                )
            t = prm.fields[0]
            if t not in self.types:
                raise ModelError(
                    f"execution parameter {prm.name}: undefined type '{t}'",
                    prm.src,
                    did_you_mean(t, self.types),
                )
            if any(prm.name == n for n, _ in out):
                raise ModelError(f"execution parameter {prm.name} is listed twice", prm.src)
            out.append((prm.name, t))
        return tuple(out)

    def prob(
        self,
        spec: ProbSpec | None,
        p: PLPDoc,
        params: tuple[tuple[str, str], ...],
        what: str,
        complement: bool = False,
    ) -> Expr:
        """A (conditional) probability as an expression over the executed action."""
        if spec is None:
            raise ModelError(f"{p.kind} PLP '{p.name}' has no <{what}>", p.src)
        f = (lambda x: 1.0 - x) if complement else (lambda x: x)
        if spec.value is not None:
            return Const(round(f(spec.value), 12))
        out: Expr = Const(0.0)  # no condition holds: documented as probability 0
        for c, v, _src in reversed(spec.conditional):
            sc = Scope(dict(params), what=f"'{p.name}'")
            body = self.cond(c, sc, f"<{what}> of '{p.name}'")
            guard = exists(params, and_(Action(p.name, tuple(Var(n) for n, _ in params)), body))
            out = If(guard, Const(round(f(v), 12)), out)
        return out

    def observed(self, p: ObserveDoc, params: tuple[tuple[str, str], ...]) -> Expr:
        """What an Observe PLP reports on, over the action's parameters (next state)."""
        if p.goal_parameter is not None:
            g = p.goal_parameter
            f = self._fluent(g.name, g.src)
            if len(g.fields) != len(f.params):
                raise ModelError(
                    f"'{g.name}' takes {len(f.params)} argument(s), got {len(g.fields)}", g.src
                )
            args = []
            for i, (a, t) in enumerate(zip(g.fields, f.params, strict=True)):
                if a.startswith("?") and a not in dict(params):
                    same = [n for n, pt in params if pt == t]
                    if len(same) != 1:
                        raise ModelError(
                            f"argument {i + 1} of the observed '{g.name}' is {a}, which is not "
                            f"an execution parameter of '{p.name}'",
                            g.src,
                            did_you_mean(a, [n for n, _ in params]),
                        )
                    self.notes.append(
                        f"{Path(g.src.file).name}:{g.src.line}: the observed '{g.name}' names "
                        f"{a}, which is not an execution parameter of '{p.name}'; read as "
                        f"{same[0]}, its only '{t}' parameter"
                    )
                    a = same[0]
                args.append(a)
            sc = Scope(dict(params), what=f"'{p.name}'")
            return self.pred(g.name, tuple(args), sc, g.src)
        if p.goal_condition is not None:
            sc = Scope(dict(params), what=f"'{p.name}'")
            return self.cond(p.goal_condition, sc, f"the observation goal of '{p.name}'")
        raise ModelError(
            f"Observe PLP '{p.name}' has neither <observation_goal_parameter> nor "
            "<observation_goal_condition>",
            p.src,
        )

    # -- effects -----------------------------------------------------------------------------
    def idiom(
        self, c: Cond, p: PLPDoc, params: tuple[tuple[str, str], ...], sc: Scope
    ) -> tuple[list[Expr], list[Cond]]:
        """Split an effect condition into constraints from the action-named idiom and the
        remaining conditions; records substitutions/ignored names in ``sc``."""
        conj: list[Cond] = []

        def flatten(x: Cond) -> None:
            if isinstance(x, JunctionCond) and x.op == "and":
                for i in x.items:
                    flatten(i)
            elif isinstance(x, QuantCond) and x.op == "exists" and not any(x.params):
                flatten(x.body)
            else:
                conj.append(x)

        flatten(c)
        constraints: list[Expr] = []
        rest: list[Cond] = []
        pnames = [n for n, _ in params]
        for x in conj:
            if not (isinstance(x, PredCond) and x.name not in self.fluents):
                rest.append(x)
                continue
            if x.name != p.name:
                if x.name in self.plp_names:
                    raise ModelError(
                        f"an effect of '{p.name}' is conditioned on another action "
                        f"'{x.name}': only one action runs per step, so it never applies",
                        x.src,
                        f"name this action: '{p.name}'",
                    )
                close = did_you_mean(x.name, self.fluents)
                if close:
                    raise ModelError(f"undefined state variable '{x.name}'", x.src, close)
                log.info(
                    "%s: '%s' is read as the action-named condition of '%s'", x.src, x.name, p.name
                )
            if len(x.args) == len(params):  # positional, like the converter's RDDL output
                for i, a in enumerate(x.args):
                    target, t = params[i]
                    if a.startswith("?"):
                        a = sc.sub.get(a, a)
                        if a in pnames:
                            if dict(params)[a] != t:
                                raise ModelError(
                                    f"argument {i + 1} of the action-named condition "
                                    f"'{x.name}' is {a}, a '{dict(params)[a]}', but parameter "
                                    f"{i + 1} of '{p.name}' ({target}) is a '{t}'",
                                    x.src,
                                    "list the arguments in the order of the execution parameters",
                                )
                            if a != target:
                                constraints.append(Op("==", (Var(target), Var(a))))
                        else:
                            sc.sub[a] = target
                    else:
                        constraints.append(
                            Op(
                                "==",
                                (
                                    Var(target),
                                    self.arg(a, t, sc, x.src, f"argument {i + 1} of '{x.name}'"),
                                ),
                            )
                        )
            else:  # by name, like the generated Java simulator
                if x.name == p.name:
                    raise ModelError(
                        f"'{p.name}' takes {len(params)} argument(s), got {len(x.args)} in "
                        "this action-named condition",
                        x.src,
                    )
                for a in x.args:
                    if not a.startswith("?"):
                        raise ModelError(
                            f"argument '{a}' of the action-named condition '{x.name}': with "
                            f"{len(x.args)} arguments for {len(params)} parameters arguments "
                            "are matched by name, so only ?parameters are allowed",
                            x.src,
                        )
                    if a not in pnames:
                        sc.ignored.add(a)
        return constraints, rest

    def effects(
        self,
        effs: tuple[Effect, ...],
        p: PLPDoc,
        params: tuple[tuple[str, str], ...],
        sc: Scope,
        cond: Expr,
        qvars: tuple[tuple[str, str], ...],
        out: list[Rule],
    ) -> None:
        where = f"the effects of '{p.name}'"
        for e in effs:
            if isinstance(e, PredEffect | AssignEffect):
                f = self._fluent(e.name, e.src)
                if f.kind == "nonfluent":
                    raise ModelError(
                        f"'{e.name}' is a constant (is_constant=\"true\"); an "
                        "action cannot change it",
                        e.src,
                    )
                if isinstance(e, AssignEffect):
                    value = (
                        self._bool_text(e.expression, e.src, f"assignment to '{e.name}'")
                        if e.expression.strip().lower() in ("true", "false")
                        else None
                    )
                    if value is None:
                        raise ModelError(
                            f"assignment of the expression {e.expression!r} to '{e.name}' "
                            "cannot be modelled: only boolean state variables exist",
                            e.src,
                            "use <predicate_effect> (true) or <not_effect> (false)",
                        )
                else:
                    value = e.value
                fl = self.pred(e.name, e.args, sc, e.src)
                out.append(Rule(p.name, e.name, fl.args, value, e.upon, cond, qvars, e.src))
            elif isinstance(e, CondEffect):
                inner = Scope(dict(sc.vars), None, set(sc.ignored), dict(sc.sub), sc.what)
                constraints, rest = self.idiom(e.cond, p, params, inner)
                body = [self.cond(x, inner, where) for x in rest]
                self.effects(
                    e.effects, p, params, inner, and_(cond, *constraints, *body), qvars, out
                )
            elif isinstance(e, ForallEffect):
                names = [n if n.startswith("?") else "?" + n for n in e.params if n]
                inner = Scope(dict(sc.vars), None, set(sc.ignored), dict(sc.sub), sc.what)
                for n in names:
                    inner.vars[n] = None
                start = len(out)
                self.effects(e.effects, p, params, inner, cond, qvars, out)
                new_q = []
                for n in names:
                    t = inner.vars.get(n)
                    if t is None:
                        raise ModelError(
                            f"cannot tell the type of {n} in <forall_effect>: "
                            "use it as an argument of a state variable",
                            e.src,
                        )
                    new_q.append((n, t))
                for r in out[start:]:
                    r.qvars = r.qvars + tuple(new_q)

    # -- Maintain and Detect ------------------------------------------------------------------
    def literals(
        self, c: Cond, params: tuple[tuple[str, str], ...], p: PLPDoc, what: str
    ) -> list[tuple[Fluent, bool, SourceRef]]:
        """A condition the action *establishes*: a conjunction of state variables and their
        negations, as (fluent over the parameters, value) pairs."""
        if isinstance(c, JunctionCond) and c.op == "and":
            return [x for item in c.items for x in self.literals(item, params, p, what)]
        value = True
        body = c
        if isinstance(c, NotCond):
            value, body = False, c.body
        if not isinstance(body, PredCond):
            raise ModelError(
                f"{what} of '{p.name}' is established by the action, so it must be a "
                "state variable, its negation, or an AND of those",
                getattr(body, "src", p.src),
                "write it with <predicate_condition>, <not_condition> and <AND>",
            )
        f = self._fluent(body.name, body.src)
        if f.kind == "nonfluent":
            raise ModelError(
                f"{what} of '{p.name}' names the constant '{body.name}' "
                '(is_constant="true"), which no action can change',
                body.src,
            )
        sc = Scope(dict(params), what=f"'{p.name}'")
        return [(self.pred(body.name, body.args, sc, body.src), value, body.src)]

    def maintain_success(self, p: MaintainDoc, params: tuple[tuple[str, str], ...]) -> Expr:
        """P(success): ``success_probability``, else 1 - ``general_failure_probability``,
        else 1 - the failure modes' probabilities."""
        if p.success_probability is not None:
            return self.prob(p.success_probability, p, params, "success_probability")
        if p.general_failure_probability is not None:
            return self.prob(
                p.general_failure_probability,
                p,
                params,
                "general_failure_probability",
                complement=True,
            )
        if p.failure_modes:
            total = sum(self.mode_weights(p))
            if total > 1.0 + 1e-9:
                raise ModelError(
                    f"the failure modes of Maintain PLP '{p.name}' have probabilities summing "
                    f"to {total:g}, over 1",
                    p.failure_modes[0].src,
                )
            return Const(round(max(0.0, 1.0 - total), 12))
        raise ModelError(
            f"Maintain PLP '{p.name}' has no <success_probability> (nor "
            "<general_failure_probability> or <failure_modes>)",
            p.src,
            'add <success_probability><probability value="..."/></success_probability>',
        )

    @staticmethod
    def mode_weights(p: MaintainDoc) -> list[float]:
        out = []
        for fm in p.failure_modes:
            if fm.prob.value is None:
                raise ModelError(
                    f"failure mode of Maintain PLP '{p.name}': a conditional probability "
                    "cannot be modelled here (the mode is chosen among failures by its weight)",
                    fm.src,
                    'give <probability value="..."/>',
                )
            out.append(fm.prob.value)
        return out

    def maintain(
        self,
        p: MaintainDoc,
        params: tuple[tuple[str, str], ...],
        runs: Expr,
        success: Expr,
        extra_fluents: dict[str, FluentDef],
        rules: list[Rule],
    ) -> list[Expr]:
        """Lower what a Maintain PLP does; returns the extra preconditions.

        Success establishes the maintained condition and the success termination condition.
        Failure picks one failure mode (weighted by its probability) and establishes its
        condition; without failure-mode conditions a single failure termination condition is
        established instead. ``initially_true`` makes the condition a precondition."""
        if p.maintained_condition is None:
            raise ModelError(f"Maintain PLP '{p.name}' has no <maintained_condition>", p.src)
        sc = Scope(dict(params), what=f"'{p.name}'")
        extra_pre: list[Expr] = []
        if p.initially_true:
            extra_pre.append(
                self.cond(p.maintained_condition, sc, f"the maintained condition of '{p.name}'")
            )
        on_success = self.literals(p.maintained_condition, params, p, "the maintained condition")
        for c in p.success_termination:
            on_success += self.literals(c, params, p, "the success termination condition")
        for fl, value, src in on_success:
            rules.append(Rule(p.name, fl.name, fl.args, value, "success", TRUE, (), src))
        if any(fm.cond is not None for fm in p.failure_modes):
            weights = self.mode_weights(p)
            if sum(weights) <= 0:
                raise ModelError(
                    f"the failure modes of Maintain PLP '{p.name}' all have probability 0",
                    p.failure_modes[0].src,
                )
            previous: list[Expr] = []
            last = max(k for k, fm in enumerate(p.failure_modes) if fm.cond is not None)
            for k, (fm, w) in enumerate(zip(p.failure_modes, weights, strict=True)):
                if k > last:  # only <description/> modes follow: nothing left to sample
                    break
                rest = sum(weights[k:])
                share = Const(round(w / rest, 12)) if rest > 0 else Const(0.0)
                name = f"failmode_{p.name}_{k + 1}"
                when = and_(runs, not_(success), *(not_(x) for x in previous))
                extra_fluents[name] = FluentDef(
                    name,
                    (),
                    "interm",
                    "bool",
                    False,
                    cpf=CPF((), If(when, Bernoulli(share), FALSE), fm.src),
                    src=fm.src,
                )
                previous.append(Fluent(name))
                if fm.cond is None:  # a <description/>: the failure changes nothing modelled
                    continue
                for fl, value, src in self.literals(fm.cond, params, p, "a failure mode"):
                    rules.append(
                        Rule(p.name, fl.name, fl.args, value, "failure", Fluent(name), (), src)
                    )
            if p.failure_termination:
                self.notes.append(
                    f"{Path(p.file).name}: Maintain PLP '{p.name}': its failure modes say what "
                    "a failure establishes; <failure_termination_conditions> is documentation"
                )
        elif len(p.failure_termination) == 1:
            for fl, value, src in self.literals(
                p.failure_termination[0], params, p, "the failure termination condition"
            ):
                rules.append(Rule(p.name, fl.name, fl.args, value, "failure", TRUE, (), src))
        elif len(p.failure_termination) > 1:
            raise ModelError(
                f"Maintain PLP '{p.name}' has {len(p.failure_termination)} failure termination "
                "conditions and no failure mode that says which one a failure establishes",
                p.src,
                "add <failure_modes> with one <failure_mode> (condition + probability) each",
            )
        return extra_pre

    def detect_probability(self, p: DetectDoc, params: tuple[tuple[str, str], ...]) -> Expr:
        """P(detected) in the state where the action runs: ``success_prob_given_condition``
        given the detection goal (one probability: true positives only, no false positives),
        or its list of conditional probabilities (e.g. the goal and its negation)."""
        if p.detection_goal is None:
            raise ModelError(f"Detect PLP '{p.name}' has no <detection_goal>", p.src)
        sc = Scope(dict(params), what=f"'{p.name}'")
        self.cond(p.detection_goal, sc, f"the detection goal of '{p.name}'")
        spec = p.success_prob_given_condition
        what = "success_prob_given_condition"
        if spec is not None and spec.value is not None:
            spec = ProbSpec(None, ((p.detection_goal, spec.value, spec.src),), spec.src)
        return self.prob(spec, p, params, what)

    # -- the whole model ---------------------------------------------------------------------
    def build(self, invalid_penalty: float | None, sources: tuple[str, ...]) -> Model:
        self.lower_types()
        self.lower_state_variables()
        nonfluents = self.lower_constants()
        initial = self.lower_initial()
        all_params = {n for p in self.plps for n, _ in self.params(p)}
        prefix = "?v"
        while any(n.startswith(prefix) for n in all_params):
            prefix = "?_" + prefix[1:]
        actions: dict[str, ActionDef] = {}
        rules: list[Rule] = []
        reward_terms: list[Expr] = []
        extra_types: dict[str, TypeDef] = {}
        extra_fluents: dict[str, FluentDef] = {}
        for p in self.plps:
            params = self.params(p)
            pvars = tuple(Var(n) for n, _ in params)
            me = Action(p.name, pvars)
            runs = exists(params, me)
            sc = Scope(dict(params), what=f"'{p.name}'")
            pre = and_(
                *(self.cond(c, sc, f"the preconditions of '{p.name}'") for c in p.preconditions)
            )
            if p.action_cost is None:
                raise ModelError(
                    f"PLP '{p.name}' has no action_cost attribute: ROS-POMDP charges a cost per "
                    "execution",
                    p.src,
                    'add action_cost="0" for a free action',
                )
            cost = p.action_cost
            reward_terms.append(If(runs, Const(-cost), Const(0.0)))
            succ = f"success_{p.name}"
            if isinstance(p, AchieveDoc) and (
                p.success_probability is None and p.general_failure_probability is not None
            ):  # the XSD allows success = 1 - general failure
                p_succ = self.prob(
                    p.general_failure_probability,
                    p,
                    params,
                    "general_failure_probability",
                    complement=True,
                )
            elif isinstance(p, AchieveDoc):
                p_succ = self.prob(p.success_probability, p, params, "success_probability")
            elif isinstance(p, MaintainDoc):
                p_succ = self.maintain_success(p, params)
            elif isinstance(p, DetectDoc):
                p_succ = self.detect_probability(p, params)
            else:
                assert isinstance(p, ObserveDoc)
                p_succ = self.prob(
                    p.failure_to_observe,
                    p,
                    params,
                    "failure_to_observe_probability",
                    complement=True,
                )
            extra_fluents[succ] = FluentDef(
                succ,
                (),
                "interm",
                "bool",
                False,
                cpf=CPF((), If(runs, Bernoulli(p_succ), FALSE), p.src),
                src=p.src,
            )
            obs_name = f"obsrv_{p.name}"
            observes: tuple[str, ...] = ()
            tname = f"obs_{p.name}"
            S = Fluent(succ)
            if isinstance(p, MaintainDoc):
                pre = and_(pre, *self.maintain(p, params, runs, S, extra_fluents, rules))
            if isinstance(p, AchieveDoc | MaintainDoc | DetectDoc):
                names = DETECT_OBS if isinstance(p, DetectDoc) else ACHIEVE_OBS
                if isinstance(p, DetectDoc) or p.success_observable is not False:
                    extra_types[tname] = TypeDef(tname, names, enum=True, src=p.src)
                    expr: Expr = If(S, Obj(tname, names[1]), Obj(tname, names[0]))
                    extra_fluents[obs_name] = FluentDef(
                        obs_name,
                        (),
                        "observ",
                        tname,
                        0,  # "failure" / "not_detected"
                        cpf=CPF((), expr, p.src),
                        src=p.src,
                    )
                    observes = (obs_name,)
            else:
                assert isinstance(p, ObserveDoc)
                if p.confidence is not None:
                    raise ModelError(
                        f"Observe PLP '{p.name}': a confidence interval describes a real-valued "
                        "reading, which cannot be modelled",
                        p.src,
                        "use <probability_given_observed_value>",
                    )
                q = self.prob(p.correct_observation, p, params, "probability_given_observed_value")
                nq = (
                    Const(round(1.0 - q.value, 12))
                    if isinstance(q, Const)
                    else Op("-", (Const(1.0), q))
                )
                seen = exists(params, and_(me, prime(self.observed(p, params))))
                T, F = Obj(tname, "observed_true"), Obj(tname, "observed_false")
                expr = If(
                    not_(S),
                    Obj(tname, "failure"),
                    If(seen, Discrete(((T, q), (F, nq))), Discrete(((T, nq), (F, q)))),
                )
                extra_types[tname] = TypeDef(tname, OBSERVE_OBS, enum=True, src=p.src)
                extra_fluents[obs_name] = FluentDef(
                    obs_name, (), "observ", tname, 0, cpf=CPF((), expr, p.src), src=p.src
                )
                observes = (obs_name,)
            self.effects(
                p.side_effects, p, params, Scope(dict(params), what=f"'{p.name}'"), TRUE, (), rules
            )
            meta = [("plp", p.kind), ("cost", f"{cost:g}")]
            actions[p.name] = ActionDef(p.name, params, pre, observes, tuple(meta), p.src)

        by_fluent: dict[str, list[Rule]] = {}
        for r in rules:
            by_fluent.setdefault(r.fluent, []).append(r)
        param_of = {p.name: self.params(p) for p in self.plps}
        fluents: dict[str, FluentDef] = {}
        for name, f in self.fluents.items():
            rs = by_fluent.get(name)
            if not rs or f.kind != "state":
                fluents[name] = f
                continue
            cvars = tuple(f"{prefix}{i + 1}" for i in range(len(f.params)))
            expr = Fluent(name, tuple(Var(v) for v in cvars))
            for r in reversed(rs):
                expr = If(self.rule_condition(r, param_of[r.action], cvars), Const(r.value), expr)
            fluents[name] = FluentDef(
                f.name, f.params, f.kind, f.range, f.default, CPF(cvars, expr, rs[0].src), src=f.src
            )
        fluents.update(extra_fluents)
        types = dict(self.types)
        types.update(extra_types)

        goal = None
        if self.env.goal is not None:
            free: dict[str, str] = {}
            sc = Scope({}, free, what="the goal")
            g = self.cond(self.env.goal.cond, sc, "the goal")
            goal = Goal(exists(tuple(free.items()), g), self.env.goal.reward, self.env.goal.src)
        reward: Expr = Const(0.0)
        if len(reward_terms) == 1:
            reward = reward_terms[0]
        elif reward_terms:
            reward = Op("+", tuple(reward_terms))
        penalty = invalid_penalty
        if penalty is None:
            penalty = self.env.invalid_action_penalty
        if penalty is None:
            penalty = DEFAULT_INVALID_PENALTY
        if penalty > 0:
            log.warning(
                "invalid-action penalty %g is positive: it is a reward, so invalid "
                "actions will be encouraged",
                penalty,
            )
        return Model(
            name=self.env.name,
            types=types,
            fluents=fluents,
            actions=actions,
            reward=reward,
            initial=initial,
            nonfluent_values=nonfluents,
            goal=goal,
            horizon=self.env.horizon,
            episode_steps=PLP_EPISODE_STEPS,
            discount=self.env.discount,
            invalid_penalty=float(penalty),
            sources=sources,
            src=self.env.src,
        )

    def rule_condition(
        self, r: Rule, params: tuple[tuple[str, str], ...], cvars: tuple[str, ...]
    ) -> Expr:
        """``exists_{params} [action(params) ^ args == cvars ^ gate ^ cond]`` with each
        parameter that equals a CPF variable substituted away (the converter's form)."""
        sigma: dict[str, Expr] = {}
        eqs: list[Expr] = []
        for v, a in zip(cvars, r.args, strict=True):
            if isinstance(a, Var) and a.name in dict(params) and a.name not in sigma:
                sigma[a.name] = Var(v)
            elif isinstance(a, Var) and a.name in {n for n, _ in r.qvars} and a.name not in sigma:
                sigma[a.name] = Var(v)
            else:
                eqs.append(Op("==", (Var(v), a)))
        gate: list[Expr] = []
        if r.upon == "success":
            gate = [Fluent(f"success_{r.action}")]
        elif r.upon == "failure":
            gate = [not_(Fluent(f"success_{r.action}"))]
        body = and_(Action(r.action, tuple(Var(n) for n, _ in params)), *eqs, r.cond)
        body = subst(body, sigma)
        rest = [(n, t) for n, t in tuple(params) + r.qvars if n not in sigma]
        # the gate first: success_<action> is false unless that action runs, so evaluators
        # that short-circuit skip the quantifier for every other action
        return and_(*gate, exists(rest, body))


# ----------------------------------------------------------------------------- folders
@dataclass
class PLPFolder:
    """Everything read from one folder: the documents, the model and notes for the user."""

    documents: list[Document]
    model: Model | None
    notes: list[str]


def read_documents(
    path: str | Path, limits: Limits | None = None
) -> tuple[EnvDoc | None, list[Document], list[str]]:
    """Every XML file of a folder as a document, plus notes on what is documentation only."""
    folder = Path(path)
    if not folder.is_dir():
        raise ModelError("not a folder", SourceRef(str(folder)))
    envs: list[EnvDoc] = []
    docs: list[Document] = []
    notes: list[str] = []
    for f in sorted(folder.iterdir()):
        if not f.is_file() or f.suffix.lower() != ".xml" or f.name.startswith("."):
            continue
        d = read_document(f, limits)
        docs.append(d)
        if isinstance(d, EnvDoc):
            envs.append(d)
        elif isinstance(d, GlueDoc):
            notes.append(
                f"{f.name}: glue file, documentation only (ROS topics are not used by the planner)"
            )
    if len(envs) > 1:
        raise ModelError(
            "more than one environment file: " + ", ".join(Path(e.file).name for e in envs),
            SourceRef(str(folder)),
            "keep exactly one environment*.xml per model folder",
        )
    env = envs[0] if envs else None
    if env is not None:
        if not Path(env.file).name.startswith("environment"):
            pass  # any root <environment_file> is accepted; the loader looks for environment*
        if env.temporal_src is not None:
            notes.append(
                f"{Path(env.file).name}: <temporal> is documentation only (time "
                "rewards, termination time and timed environment changes are not "
                "modelled)"
            )
        if env.max_concurrent_actions not in (None, 1):
            notes.append(
                f"{Path(env.file).name}: max_concurrent_actions="
                f"{env.max_concurrent_actions} is kept as documentation; one action "
                "runs per step"
            )
    for n in notes:
        log.info("%s", n)
    return env, docs, notes


def read_plp_folder_full(
    path: str | Path, invalid_penalty: float | None = None, limits: Limits | None = None
) -> PLPFolder:
    """Read a PLP model folder into documents, the model, and notes; ``limits`` (default:
    ``Limits.from_env()``) bound nesting and grounded sizes."""
    limits = resolve(limits)
    env, docs, notes = read_documents(path, limits)
    if env is None:
        raise ModelError(
            "no environment file in this folder",
            SourceRef(str(path)),
            "a PLP model needs one environment*.xml with <environment_file>",
        )
    plps = [d for d in docs if isinstance(d, AchieveDoc | ObserveDoc | MaintainDoc | DetectDoc)]
    if not plps:
        raise ModelError(
            "no PLP (Achieve, Observe, Maintain or Detect) in this folder: the model has no "
            "actions",
            SourceRef(str(path)),
        )
    sources = tuple(d.file for d in docs)  # type: ignore[union-attr]
    lowerer = Lowerer(env, plps)
    model = lowerer.build(invalid_penalty, sources)
    check_limits(model, limits)
    for n in lowerer.notes:
        log.info("%s", n)
    return PLPFolder(docs, model, notes + lowerer.notes)


def read_plp_folder(
    path: str | Path, invalid_penalty: float | None = None, limits: Limits | None = None
) -> Model:
    """Read a folder with one Environment file and PLP files into the model.

    ``invalid_penalty`` (a reward, e.g. -3400) overrides the Environment file's
    ``invalid_action_penalty``; without either the original Solver's -400 is used.
    ``limits`` bound nesting and grounded sizes (``rospomdp.model.limits``).
    """
    model = read_plp_folder_full(path, invalid_penalty, limits).model
    assert model is not None
    return model


__all__ = ["PLPFolder", "read_plp_folder", "read_plp_folder_full", "read_documents", "Param"]
