"""Typed documents for PLP files (Achieve, Observe, Maintain, Detect), glue files and the
Environment file, built from the safe XML tree and validated with file:line errors.

This layer knows the file formats (the PLP and Environment XML dialect of ROS-POMDP) but no planning semantics: it checks what a
single file can check on its own (element and attribute names, numbers, probabilities in
[0, 1], choice weights, the file name matching ``name``). Names of state variables and objects
are resolved later, when a folder is lowered to the model (``lower.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from rospomdp.errors import ModelError, SourceRef, did_you_mean
from rospomdp.io.plp.schema import CONDITIONS, EFFECTS, PLP_ROOTS, validate
from rospomdp.io.plp.xmlsafe import XNode, parse_xml_file
from rospomdp.model.limits import Limits, resolve

UPON_VALUES = ("always", "success", "failure")
OPERATORS = ("=", "!=", "less", "less_equal", "greater", "greater_equal")


# ----------------------------------------------------------------------------- conditions
@dataclass(frozen=True)
class PredCond:
    """``name(args)``; args are ``?var``, ``$object`` or (2016 files) bare names."""

    name: str
    args: tuple[str, ...]
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class FormulaCond:
    """A free-text comparison ``lhs op rhs`` or ``lhs in range`` (documentation only)."""

    key: str
    lhs: str
    op: str | None
    rhs: str | None
    range: tuple[str, bool, str, bool] | None
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class NotCond:
    body: Cond
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class JunctionCond:
    """``AND`` / ``OR`` of its items."""

    op: str  # "and" | "or"
    items: tuple[Cond, ...]
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class QuantCond:
    """``forall`` / ``exists`` over named parameters (``""`` = the converter's dummy)."""

    op: str  # "forall" | "exists"
    params: tuple[str, ...]
    body: Cond
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class BernoulliCond:
    """ROS-POMDP's ``bernoulli_sample_condition``: true with probability ``p``."""

    p: float
    src: SourceRef = field(compare=False)


Cond = PredCond | FormulaCond | NotCond | JunctionCond | QuantCond | BernoulliCond


# ----------------------------------------------------------------------------- effects
@dataclass(frozen=True)
class PredEffect:
    """Set ``name(args)`` to ``value`` (``not_effect`` gives False)."""

    name: str
    args: tuple[str, ...]
    value: bool
    upon: str
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class AssignEffect:
    name: str
    args: tuple[str, ...]
    expression: str
    upon: str
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class ForallEffect:
    params: tuple[str, ...]
    effects: tuple[Effect, ...]
    upon: str
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class CondEffect:
    cond: Cond
    effects: tuple[Effect, ...]
    upon: str
    src: SourceRef = field(compare=False)


Effect = PredEffect | AssignEffect | ForallEffect | CondEffect


# ----------------------------------------------------------------------------- probabilities
@dataclass(frozen=True)
class ProbSpec:
    """A probability, or a list of (condition, probability) pairs."""

    value: float | None
    conditional: tuple[tuple[Cond, float, SourceRef], ...]
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class Distribution:
    """A runtime distribution (documentation only): kind and its parameter strings."""

    kind: str
    params: tuple[tuple[str, str], ...]
    cond: Cond | None
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class Param:
    name: str
    fields: tuple[str, ...]
    read_frequency: str | None
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class FailureMode:
    cond: Cond | None
    description: str | None
    prob: ProbSpec
    src: SourceRef = field(compare=False)


# ----------------------------------------------------------------------------- PLP documents
@dataclass(frozen=True, kw_only=True)
class PLPDoc:
    """What every PLP type shares (the common part of the four XSDs + ROS-POMDP attributes)."""

    kind: str  # "achieve" | "observe" | "maintain" | "detect"
    name: str
    file: str
    src: SourceRef = field(compare=False)
    version: str | None = None
    glue_file: str | None = None
    action_cost: float | None = None
    success_observable: bool | None = None
    execution_parameters: tuple[Param, ...] = ()
    input_parameters: tuple[Param, ...] = ()
    output_parameters: tuple[Param, ...] = ()
    non_observable: tuple[Param, ...] = ()
    variables: tuple[tuple[str, str | None], ...] = ()
    constants: tuple[tuple[str, str | None, str | None], ...] = ()
    resources: tuple[str, ...] = ()
    preconditions: tuple[Cond, ...] = ()
    concurrency_conditions: tuple[Cond, ...] = ()
    concurrent_modules: tuple[tuple[str, str], ...] = ()
    side_effects: tuple[Effect, ...] = ()
    progress_measures: tuple[Cond, ...] = ()
    runtime_given_success: tuple[Distribution, ...] = ()
    runtime_given_failure: tuple[Distribution, ...] = ()


@dataclass(frozen=True, kw_only=True)
class AchieveDoc(PLPDoc):
    achievement_goal: Cond | None = None
    success_termination: tuple[Cond, ...] = ()
    success_probability: ProbSpec | None = None
    failure_modes: tuple[FailureMode, ...] = ()
    general_failure_probability: ProbSpec | None = None
    failure_termination: tuple[Cond, ...] = ()


@dataclass(frozen=True, kw_only=True)
class ObserveDoc(PLPDoc):
    goal_condition: Cond | None = None
    result_parameter_name: str | None = None
    goal_parameter: Param | None = None
    failure_to_observe: ProbSpec | None = None
    failure_termination: tuple[Cond, ...] = ()
    correct_observation: ProbSpec | None = None
    confidence: tuple[str, ...] | None = None  # (lower, upper, level) of a confidence interval


@dataclass(frozen=True, kw_only=True)
class MaintainDoc(PLPDoc):
    maintained_condition: Cond | None = None
    initially_true: bool = True
    success_termination: tuple[Cond, ...] = ()
    failure_termination: tuple[Cond, ...] = ()
    success_probability: ProbSpec | None = None
    failure_modes: tuple[FailureMode, ...] = ()
    general_failure_probability: ProbSpec | None = None


@dataclass(frozen=True, kw_only=True)
class DetectDoc(PLPDoc):
    detection_goal: Cond | None = None
    result_parameter_name: str | None = None
    success_prob_given_condition: ProbSpec | None = None


@dataclass(frozen=True)
class GlueDoc:
    """A 2016 glue file: Python imports and parameter -> ROS topic locations."""

    file: str
    imports: tuple[tuple[str, tuple[str, ...]], ...]
    locations: tuple[tuple[Param, str, str, tuple[tuple[str, str], ...]], ...]
    src: SourceRef = field(compare=False)


# ----------------------------------------------------------------------------- environment
@dataclass(frozen=True)
class TypedObjects:
    type: str
    objects: tuple[tuple[str, SourceRef], ...]
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class StateVarDecl:
    name: str
    is_constant: bool
    type: str
    default: str | None
    param_types: tuple[str, ...]
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class ValueAssign:
    """``state_variable_with_value``: ``var(args) = value``, optionally Bernoulli(p)."""

    var: str
    args: tuple[str, ...]
    value: str
    bernoulli_p: float | None
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class OptionDoc:
    weight: float | None
    assigns: tuple[ValueAssign, ...]
    src: SourceRef = field(compare=False)


@dataclass(frozen=True)
class ChoiceDoc:
    options: tuple[OptionDoc, ...]
    src: SourceRef = field(compare=False)

    def weights(self) -> tuple[float, ...]:
        """Each option's probability: unweighted options share the remaining mass equally."""
        given = sum(o.weight for o in self.options if o.weight is not None)
        free = [o for o in self.options if o.weight is None]
        rest = max(0.0, 1.0 - given) / len(free) if free else 0.0
        return tuple(o.weight if o.weight is not None else rest for o in self.options)


@dataclass(frozen=True)
class GoalDoc:
    reward: float
    cond: Cond
    src: SourceRef = field(compare=False)


@dataclass(frozen=True, kw_only=True)
class EnvDoc:
    name: str
    file: str
    src: SourceRef = field(compare=False)
    horizon: int
    discount: float
    max_concurrent_actions: int | None = None
    version: str | None = None
    invalid_action_penalty: float | None = None
    types: tuple[TypedObjects, ...] = ()
    state_variables: tuple[StateVarDecl, ...] = ()
    intermediate_variables: tuple[StateVarDecl, ...] = ()
    constants: tuple[ValueAssign, ...] = ()
    initial: tuple[ValueAssign | ChoiceDoc, ...] = ()
    goal: GoalDoc | None = None
    temporal_src: SourceRef | None = None


Document = AchieveDoc | ObserveDoc | MaintainDoc | DetectDoc | GlueDoc | EnvDoc


# ----------------------------------------------------------------------------- helpers
def _construct(n: XNode) -> str:
    name = n.attrs.get("name")
    return f'<{n.tag} name="{name}">' if name is not None else f"<{n.tag}>"


def _err(n: XNode, msg: str, hint: str | None = None) -> ModelError:
    return ModelError(msg, n.src(_construct(n)), hint)


def _req(n: XNode, attr: str) -> str:
    if attr not in n.attrs:
        raise _err(n, f"missing required attribute '{attr}'")
    return n.attrs[attr]


def _number(n: XNode, attr: str, text: str | None = None) -> float:
    raw = n.attrs[attr] if text is None else text
    try:
        v = float(raw)
    except ValueError:
        raise _err(n, f"{attr}={raw!r}: expected a number") from None
    if not math.isfinite(v):
        raise _err(n, f"{attr}={raw!r}: expected a finite number")
    return v


def _int(n: XNode, attr: str) -> int:
    raw = n.attrs[attr]
    try:
        return int(raw)
    except ValueError:
        raise _err(n, f"{attr}={raw!r}: expected a whole number") from None


def _prob(n: XNode, attr: str = "value") -> float:
    raw = _req(n, attr)
    try:
        v = float(raw)
    except ValueError:
        raise _err(n, f"probability {attr}={raw!r}: expected a number in [0, 1]") from None
    if not 0.0 <= v <= 1.0:
        raise _err(n, f"probability {raw} is outside [0, 1]")
    return v


def _bool(n: XNode, attr: str) -> bool:
    raw = n.attrs[attr].strip().lower()
    if raw not in ("true", "false"):
        raise _err(n, f"{attr}={n.attrs[attr]!r}: expected 'true' or 'false'")
    return raw == "true"


def _upon(n: XNode, inherited: str) -> str:
    if "effecting_upon" not in n.attrs:
        return inherited
    v = n.attrs["effecting_upon"]
    if v not in UPON_VALUES:
        raise _err(
            n,
            f"effecting_upon={v!r}: expected one of {', '.join(UPON_VALUES)}",
            did_you_mean(v, UPON_VALUES),
        )
    return v


def _child(n: XNode, tag: str) -> XNode | None:
    found = [c for c in n.children if c.tag == tag]
    if len(found) > 1:
        raise _err(found[1], f"<{tag}> may appear only once inside <{n.tag}>")
    return found[0] if found else None


def _text(n: XNode) -> str:
    return n.text.strip()


# ----------------------------------------------------------------------------- conditions
def parse_cond(n: XNode) -> Cond:
    """One condition element."""
    src = n.src(_construct(n))
    if n.tag == "predicate_condition":
        return PredCond(_req(n, "name"), tuple(_req(f, "value") for f in n.children), src)
    if n.tag == "formula_condition":
        exprs = [c for c in n.children if c.tag == "expression"]
        op = _child(n, "operator")
        rng = _child(n, "inside_range")
        if not exprs or (op is None) == (rng is None):
            raise _err(
                n, "expected <expression/> then either <operator/> <expression/> or <inside_range>"
            )
        if op is not None:
            t = _req(op, "type")
            if t not in OPERATORS:
                raise _err(
                    op,
                    f"operator type={t!r}: expected one of {', '.join(OPERATORS)}",
                    did_you_mean(t, OPERATORS),
                )
            if len(exprs) != 2:
                raise _err(n, "an <operator> needs an <expression> on each side")
            return FormulaCond(
                n.attrs.get("key_description", ""),
                _req(exprs[0], "value"),
                t,
                _req(exprs[1], "value"),
                None,
                src,
            )
        assert rng is not None
        r = _child(rng, "range")
        if r is None:
            raise _err(rng, "expected one <range .../>")
        rv = (
            _req(r, "min_value"),
            _bool(r, "min_inclusive") if "min_inclusive" in r.attrs else True,
            _req(r, "max_value"),
            _bool(r, "max_inclusive") if "max_inclusive" in r.attrs else True,
        )
        return FormulaCond(
            n.attrs.get("key_description", ""), _req(exprs[0], "value"), None, None, rv, src
        )
    if n.tag == "not_condition":
        if len(n.children) != 1:
            raise _err(n, f"<not_condition> takes exactly one condition, found {len(n.children)}")
        return NotCond(parse_cond(n.children[0]), src)
    if n.tag in ("AND", "OR"):
        if not n.children:
            raise _err(n, f"<{n.tag}> needs at least one condition")
        return JunctionCond(n.tag.lower(), tuple(parse_cond(c) for c in n.children), src)
    if n.tag in ("forall_condition", "exists_condition"):
        params = tuple(_req(c, "name") for c in n.children if c.tag == "param")
        body = [c for c in n.children if c.tag != "param"]
        if not params or len(body) != 1:
            raise _err(
                n, f"<{n.tag}> takes one or more <param name=.../> then exactly one condition"
            )
        return QuantCond(n.tag.split("_")[0], params, parse_cond(body[0]), src)
    if n.tag == "bernoulli_sample_condition":
        p = _child(n, "probability")
        if p is None:
            raise _err(n, "expected <probability value=.../>")
        return BernoulliCond(_prob(p), src)
    raise _err(n, f"<{n.tag}> is not a condition", did_you_mean(n.tag, CONDITIONS))


def parse_conds(n: XNode | None) -> tuple[Cond, ...]:
    return () if n is None else tuple(parse_cond(c) for c in n.children)


# ----------------------------------------------------------------------------- effects
def parse_effect(n: XNode, upon: str = "always") -> Effect:
    src = n.src(_construct(n))
    up = _upon(n, upon)
    if n.tag == "predicate_effect":
        return PredEffect(
            _req(n, "name"), tuple(_req(f, "value") for f in n.children), True, up, src
        )
    if n.tag == "not_effect":
        if len(n.children) != 1:
            raise _err(n, "<not_effect> takes exactly one <predicate_effect>")
        inner = parse_effect(n.children[0], up)
        assert isinstance(inner, PredEffect)
        return PredEffect(inner.name, inner.args, False, inner.upon, inner.src)
    if n.tag == "assignment_effect":
        p = _child(n, "param")
        e = _child(n, "expression")
        if p is None or e is None:
            raise _err(n, "<assignment_effect> takes a <param> and an <expression/>")
        return AssignEffect(
            _req(p, "name"), tuple(_req(f, "value") for f in p.children), _req(e, "value"), up, src
        )
    if n.tag == "forall_effect":
        params = tuple(_req(c, "name") for c in n.children if c.tag == "param")
        body = [c for c in n.children if c.tag != "param"]
        if not params or not body:
            raise _err(n, "<forall_effect> takes one or more <param name=.../> then an effect")
        return ForallEffect(params, tuple(parse_effect(c, up) for c in body), up, src)
    if n.tag == "conditional_effect":
        conds = [c for c in n.children if c.tag in CONDITIONS]
        effs = [c for c in n.children if c.tag in EFFECTS]
        if len(conds) != 1 or not effs:
            raise _err(
                n,
                "<conditional_effect> takes exactly one condition then one or more "
                f"effects (found {len(conds)} condition(s), {len(effs)} effect(s))",
            )
        return CondEffect(parse_cond(conds[0]), tuple(parse_effect(c, up) for c in effs), up, src)
    raise _err(n, f"<{n.tag}> is not an effect", did_you_mean(n.tag, EFFECTS))


# ----------------------------------------------------------------------------- probabilities
def parse_prob(n: XNode | None) -> ProbSpec | None:
    """``<probability/>`` or a list of ``<conditional_probability>``."""
    if n is None:
        return None
    src = n.src(_construct(n))
    single = [c for c in n.children if c.tag == "probability"]
    conds = [c for c in n.children if c.tag == "conditional_probability"]
    if single and conds:
        raise _err(
            n, "give either one <probability/> or <conditional_probability> elements, not both"
        )
    if len(single) > 1:
        raise _err(single[1], "only one <probability/> is allowed here")
    if single:
        return ProbSpec(_prob(single[0]), (), src)
    out = []
    for c in conds:
        cs = [x for x in c.children if x.tag in CONDITIONS]
        ps = [x for x in c.children if x.tag == "probability"]
        if len(cs) != 1 or len(ps) != 1:
            raise _err(
                c, "<conditional_probability> takes one condition and one <probability value=.../>"
            )
        out.append((parse_cond(cs[0]), _prob(ps[0]), c.src(_construct(c))))
    return ProbSpec(None, tuple(out), src)


def parse_runtimes(n: XNode | None) -> tuple[Distribution, ...]:
    if n is None:
        return ()
    out = []
    for c in n.children:
        cond = None
        d = c
        if c.tag == "conditional_distribution":
            cs = [x for x in c.children if x.tag in CONDITIONS]
            ds = [x for x in c.children if x.tag == "distribution"]
            if len(cs) != 1 or len(ds) != 1:
                raise _err(
                    c, "<conditional_distribution> takes one condition and one <distribution>"
                )
            cond, d = parse_cond(cs[0]), ds[0]
        if len(d.children) != 1:
            raise _err(
                d, "<distribution> takes exactly one of uniform, normal, gamma, exp, other_dist"
            )
        k = d.children[0]
        params = tuple((p.tag, p.attrs.get("value", "")) for p in k.children)
        if k.tag == "other_dist":
            params = (("description", k.attrs.get("description", "")),)
        out.append(Distribution(k.tag, params, cond, k.src(_construct(k))))
    return tuple(out)


def _params(n: XNode | None) -> tuple[Param, ...]:
    if n is None:
        return ()
    return tuple(
        Param(
            _req(p, "name"),
            tuple(_req(f, "value") for f in p.children),
            p.attrs.get("read_frequency"),
            p.src(_construct(p)),
        )
        for p in n.children
    )


def _failure_modes(n: XNode | None) -> tuple[FailureMode, ...]:
    if n is None:
        return ()
    out = []
    for fm in n.children:
        conds = [c for c in fm.children if c.tag in CONDITIONS]
        desc = _child(fm, "description")
        probs = [c for c in fm.children if c.tag in ("probability", "conditional_probability")]
        if len(conds) + (desc is not None) != 1 or not probs:
            raise _err(
                fm,
                "<failure_mode> takes one condition (or <description/>) then a "
                "<probability/> or <conditional_probability> list",
            )
        fake = XNode("failure_mode", {}, fm.line, fm.file, children=probs)
        prob = parse_prob(fake)
        assert prob is not None
        out.append(
            FailureMode(
                parse_cond(conds[0]) if conds else None,
                desc.attrs.get("value") if desc is not None else None,
                prob,
                fm.src(_construct(fm)),
            )
        )
    return tuple(out)


# ----------------------------------------------------------------------------- PLP files
def _check_name(root: XNode, path: Path) -> str:
    name = _req(root, "name")
    if name != path.stem:
        raise _err(
            root,
            f"the PLP is named '{name}' but its file is '{path.name}': the name "
            "must equal the file name without .xml",
            f"rename the file to '{name}.xml' or set name=\"{path.stem}\"",
        )
    return name


def _common(root: XNode, path: Path, kind: str) -> dict[str, object]:
    name = _check_name(root, path)
    ps = _child(root, "parameters")
    get = (lambda t: _child(ps, t)) if ps is not None else (lambda t: None)
    variables = _child(root, "variables")
    constants = _child(root, "constants")
    resources = _child(root, "required_resources")
    modules = _child(root, "concurrent_modules")
    progress = _child(root, "progress_measures")
    cost = None
    if "action_cost" in root.attrs:
        cost = _number(root, "action_cost")
    observable = None
    if "is_action_success_observable" in root.attrs:
        observable = _bool(root, "is_action_success_observable")
    out: dict[str, object] = dict(
        kind=kind,
        name=name,
        file=str(path),
        src=root.src(_construct(root)),
        version=root.attrs.get("version"),
        glue_file=root.attrs.get("glue_file_location"),
        action_cost=cost,
        success_observable=observable,
        execution_parameters=_params(get("execution_parameters")),
        input_parameters=_params(get("input_parameters")),
        output_parameters=_params(get("output_parameters")),
        non_observable=_params(get("non_observable")),
        variables=tuple((_req(v, "name"), v.attrs.get("type")) for v in variables.children)
        if variables is not None
        else (),
        constants=tuple(
            (_req(c, "name"), c.attrs.get("type"), c.attrs.get("value")) for c in constants.children
        )
        if constants is not None
        else (),
        resources=tuple(_req(r, "name") for r in resources.children)
        if resources is not None
        else (),
        preconditions=parse_conds(_child(root, "preconditions")),
        concurrency_conditions=parse_conds(_child(root, "concurrency_conditions")),
        concurrent_modules=tuple(
            (_req(m, "name"), m.attrs.get("concurrency_type", ""))
            for m in modules.children
            if m.tag == "module"
        )
        if modules is not None
        else (),
        progress_measures=tuple(
            c for pm in (progress.children if progress is not None else []) for c in parse_conds(pm)
        ),
    )
    se = _child(root, "side_effects")
    out["side_effects"] = tuple(parse_effect(c) for c in se.children) if se is not None else ()
    if kind in ("achieve", "observe", "maintain"):
        out["runtime_given_success"] = parse_runtimes(_child(root, "runtime_given_success"))
        out["runtime_given_failure"] = parse_runtimes(_child(root, "runtime_given_failure"))
    return out


def _achieve(root: XNode, path: Path) -> AchieveDoc:
    c = _common(root, path, "achieve")
    goal = parse_conds(_child(root, "achievement_goal"))
    return AchieveDoc(
        **c,  # type: ignore[arg-type]
        achievement_goal=goal[0] if goal else None,
        success_termination=parse_conds(_child(root, "success_termination_condition")),
        success_probability=parse_prob(_child(root, "success_probability")),
        failure_modes=_failure_modes(_child(root, "failure_modes")),
        general_failure_probability=parse_prob(_child(root, "general_failure_probability")),
        failure_termination=parse_conds(_child(root, "failure_termination_condition")),
    )


def _observe(root: XNode, path: Path) -> ObserveDoc:
    c = _common(root, path, "observe")
    gc = _child(root, "observation_goal_condition")
    gp = _child(root, "observation_goal_parameter")
    if gc is not None and gp is not None:
        raise _err(
            gp,
            "an Observe PLP has either <observation_goal_condition> or "
            "<observation_goal_parameter>, not both",
        )
    goal_cond = None
    if gc is not None:
        conds = parse_conds(gc)
        if len(conds) != 1:
            raise _err(gc, "<observation_goal_condition> takes exactly one condition")
        goal_cond = conds[0]
    goal_param = None
    if gp is not None:
        ps = _params(gp)
        if len(ps) != 1:
            raise _err(gp, "<observation_goal_parameter> takes exactly one <param>")
        goal_param = ps[0]
    correct = parse_prob(_child(root, "correct_condition_observation_probability"))
    confidence = None
    cp = _child(root, "correct_param_observation_probability")
    if cp is not None:
        if correct is not None:
            raise _err(
                cp,
                "give correct_condition_observation_probability or "
                "correct_param_observation_probability, not both",
            )
        pv = _child(cp, "probability_given_observed_value")
        ci = _child(cp, "confidence_interval")
        if pv is not None:
            correct = parse_prob(pv)
        elif ci is not None:
            lo, hi, lvl = (
                _child(ci, "lower_bound"),
                _child(ci, "upper_bound"),
                _child(cp, "confidence_level"),
            )
            if lo is None or hi is None or lvl is None:
                raise _err(
                    ci,
                    "a confidence interval needs <lower_bound/>, <upper_bound/> and "
                    "a <confidence_level/>",
                )
            confidence = (_req(lo, "value"), _req(hi, "value"), str(_prob(lvl)))
        else:
            raise _err(cp, "expected <probability_given_observed_value> or <confidence_interval>")
    return ObserveDoc(
        **c,  # type: ignore[arg-type]
        goal_condition=goal_cond,
        result_parameter_name=gc.attrs.get("result_parameter_name") if gc is not None else None,
        goal_parameter=goal_param,
        failure_to_observe=parse_prob(_child(root, "failure_to_observe_probability")),
        failure_termination=parse_conds(_child(root, "failure_termination_condition")),
        correct_observation=correct,
        confidence=confidence,
    )


def _maintain(root: XNode, path: Path) -> MaintainDoc:
    c = _common(root, path, "maintain")
    mc = _child(root, "maintained_condition")
    cond = None
    initially = True
    if mc is not None:
        conds = [x for x in mc.children if x.tag in CONDITIONS]
        if len(conds) != 1:
            raise _err(mc, "<maintained_condition> takes exactly one condition")
        cond = parse_cond(conds[0])
        initially = _child(mc, "initially_false") is None
    return MaintainDoc(
        **c,  # type: ignore[arg-type]
        maintained_condition=cond,
        initially_true=initially,
        success_termination=tuple(
            parse_cond(x)
            for x in (
                _child(root, "success_termination_condition") or XNode("", {}, 0, "")
            ).children
            if x.tag != "time_exception"
        ),
        failure_termination=tuple(
            parse_cond(x)
            for x in (
                _child(root, "failure_termination_conditions") or XNode("", {}, 0, "")
            ).children
            if x.tag != "time_exception"
        ),
        success_probability=parse_prob(_child(root, "success_probability")),
        failure_modes=_failure_modes(_child(root, "failure_modes")),
        general_failure_probability=parse_prob(_child(root, "general_failure_probability")),
    )


def _detect(root: XNode, path: Path) -> DetectDoc:
    c = _common(root, path, "detect")
    dg = _child(root, "detection_goal")
    conds = parse_conds(dg)
    if dg is not None and len(conds) != 1:
        raise _err(dg, "<detection_goal> takes exactly one condition")
    return DetectDoc(
        **c,  # type: ignore[arg-type]
        detection_goal=conds[0] if conds else None,
        result_parameter_name=dg.attrs.get("result_parameter_name") if dg is not None else None,
        success_prob_given_condition=parse_prob(_child(root, "success_prob_given_condition")),
    )


def _glue(root: XNode, path: Path) -> GlueDoc:
    imports = []
    locs = []
    for c in root.children:
        if c.tag == "import":
            imports.append((_req(c, "from"), tuple(_text(x) for x in c.children)))
        else:
            p = _child(c, "param")
            t = _child(c, "ROS_topic")
            if p is None or t is None:
                raise _err(c, "<parameter_location> takes a <param> and a <ROS_topic>")
            (param,) = _params(XNode("", {}, 0, "", children=[p]))
            fields = tuple((_req(f, "field_name"), _req(f, "field_type")) for f in t.children)
            locs.append((param, _req(t, "name"), _req(t, "message_type"), fields))
    return GlueDoc(str(path), tuple(imports), tuple(locs), root.src(_construct(root)))


# ----------------------------------------------------------------------------- environment
def _assign(n: XNode) -> ValueAssign:
    sv = _child(n, "state_variable")
    val = _child(n, "value")
    if sv is None or val is None:
        raise _err(n, "<state_variable_with_value> takes a <state_variable type=...> and a <value>")
    p = None
    pt = n.attrs.get("probability_type")
    if pt is not None:
        if pt != "bernoulli":
            raise _err(
                n,
                f"probability_type={pt!r}: only 'bernoulli' is supported",
                did_you_mean(pt, ["bernoulli"]),
            )
        if "probability_parameters" not in n.attrs:
            raise _err(n, 'probability_type="bernoulli" needs probability_parameters="p"')
        p = _prob(n, "probability_parameters")
    elif "probability_parameters" in n.attrs:
        raise _err(n, 'probability_parameters needs probability_type="bernoulli"')
    args = []
    for c in sv.children:
        if c.tag != "param":
            raise _err(
                c,
                f"unknown element <{c.tag}> inside a state variable reference (expected: param)",
                did_you_mean(c.tag, ["param"]),
            )
        args.append(_req(c, "name"))
    return ValueAssign(
        _req(sv, "type"),
        tuple(args),
        _text(val),
        p,
        sv.src(f'<state_variable type="{sv.attrs.get("type", "")}">'),
    )


def _decl(n: XNode, intermediate: bool = False) -> StateVarDecl:
    for c in n.children:
        if c.tag != "parameter_type":
            raise _err(
                c,
                f"unknown element <{c.tag}> in a state variable declaration "
                "(expected: parameter_type)",
                did_you_mean(c.tag, ["parameter_type"]),
            )
    const = False
    if not intermediate and "is_constant" in n.attrs:
        const = _bool(n, "is_constant")
    return StateVarDecl(
        _req(n, "name"),
        const,
        n.attrs.get("type", "boolean"),
        n.attrs.get("default"),
        tuple(_text(c) for c in n.children),
        n.src(_construct(n)),
    )


def _env_rename_hint(name: str, stem: str) -> str:
    """What to change so that name and file agree and the file is still found: a model folder
    is recognised by its ``environment*.xml``, so only names starting with 'environment' may
    become the file name."""
    fixes = []
    if name.startswith("environment"):
        fixes.append(f"rename the file to '{name}.xml'")
    if stem.startswith("environment"):
        fixes.append(f'set name="{stem}"')
    if not fixes:
        fixes.append(
            f"rename the file to 'environment_{name}.xml' and set name=\"environment_{name}\""
        )
    return " or ".join(fixes) + " (a model folder is found by its environment*.xml)"


def _env(root: XNode, path: Path) -> EnvDoc:
    name = _req(root, "name")
    if name != path.stem:
        raise _err(
            root,
            f"the environment file is named '{name}' but its file is "
            f"'{path.name}': the name must equal the file name without .xml",
            _env_rename_hint(name, path.stem),
        )
    for a in ("horizon", "discount"):
        _req(root, a)
    horizon = _int(root, "horizon")
    if horizon < 1:
        raise _err(root, f"horizon={horizon}: expected a whole number >= 1")
    discount = _number(root, "discount")
    if not 0.0 < discount <= 1.0:
        raise _err(root, f"discount={discount}: expected a number in (0, 1]")
    mca = _int(root, "max_concurrent_actions") if "max_concurrent_actions" in root.attrs else None
    penalty = (
        _number(root, "invalid_action_penalty") if "invalid_action_penalty" in root.attrs else None
    )
    types = []
    od = _child(root, "objects_declaration")
    for t in od.children if od is not None else []:
        types.append(
            TypedObjects(
                _req(t, "type"),
                tuple((_req(o, "name"), o.src(_construct(o))) for o in t.children),
                t.src(f'<typed_objects type="{t.attrs.get("type", "")}">'),
            )
        )
    svt = _child(root, "state_variable_types")
    ivs = _child(root, "intermediate_variables")
    acv = _child(root, "assign_constants_values")
    initial: list[ValueAssign | ChoiceDoc] = []
    ini = _child(root, "initial_state")
    for c in ini.children if ini is not None else []:
        if c.tag == "state_variable_with_value":
            initial.append(_assign(c))
            continue
        opts = []
        for o in c.children:
            w = None
            if "weight" in o.attrs:
                w = _number(o, "weight")
                if not 0.0 <= w <= 1.0:
                    raise _err(o, f"option weight {o.attrs['weight']} is outside [0, 1]")
            opts.append(OptionDoc(w, tuple(_assign(a) for a in o.children), o.src("<option>")))
        if not opts:
            raise _err(c, "<choice> needs at least one <option>")
        total = sum(o.weight for o in opts if o.weight is not None)
        if total > 1.0 + 1e-9:
            raise _err(c, f"the option weights of this choice sum to {total:g}, more than 1")
        if all(o.weight is not None for o in opts) and abs(total - 1.0) > 1e-9:
            raise _err(
                c,
                f"the option weights of this choice sum to {total:g}, not 1",
                "give every option a weight that sums to 1, or leave one option "
                "without a weight to take the rest",
            )
        initial.append(ChoiceDoc(tuple(opts), c.src("<choice>")))
    goal = None
    gs = _child(root, "goal_state")
    if gs is not None:
        if len(gs.children) != 1:
            raise _err(
                gs,
                f"<goal_state> takes exactly one condition (use <AND> for several), "
                f"found {len(gs.children)}",
            )
        reward = _number(gs, "goal_reward") if "goal_reward" in gs.attrs else 0.0
        goal = GoalDoc(reward, parse_cond(gs.children[0]), gs.src("<goal_state>"))
    temporal = _child(root, "temporal")
    if temporal is not None:  # documentation only: check its effects parse
        for ch in temporal.children:
            for tc in ch.children:
                for ce in tc.children:
                    parse_effect(ce)
    return EnvDoc(
        name=name,
        file=str(path),
        src=root.src(_construct(root)),
        horizon=horizon,
        discount=discount,
        max_concurrent_actions=mca,
        version=root.attrs.get("version"),
        invalid_action_penalty=penalty,
        types=tuple(types),
        state_variables=tuple(_decl(s) for s in svt.children) if svt is not None else (),
        intermediate_variables=tuple(_decl(s, True) for s in ivs.children)
        if ivs is not None
        else (),
        constants=tuple(_assign(a) for a in acv.children) if acv is not None else (),
        initial=tuple(initial),
        goal=goal,
        temporal_src=temporal.src("<temporal>") if temporal is not None else None,
    )


ROOTS = {
    "achieve_plp": _achieve,
    "observe_plp": _observe,
    "maintain_plp": _maintain,
    "detect_plp": _detect,
    "code_generator_glue": _glue,
    "environment_file": _env,
}


def read_document(path: str | Path, limits: Limits | None = None) -> Document:
    """Read one PLP, glue or Environment file into its typed document (no name resolution)."""
    p = Path(path)
    root = parse_xml_file(p, resolve(limits).max_depth)
    build = ROOTS.get(root.tag)
    if build is None:
        raise ModelError(
            f"unknown root element <{root.tag}>: expected one of "
            + ", ".join(f"<{r}>" for r in ROOTS),
            root.src(f"<{root.tag}>"),
            did_you_mean(root.tag, ROOTS),
        )
    validate(root)
    return build(root, p)  # type: ignore[operator,no-any-return,return-value]


def read_plp_file(path: str | Path) -> PLPDoc:
    """Read one PLP file (Achieve, Observe, Maintain or Detect) as a document."""
    d = read_document(path)
    if not isinstance(d, PLPDoc):
        raise ModelError(
            f"not a PLP file: its root is a {'glue file' if isinstance(d, GlueDoc) else 'environment file'}",
            d.src,
            f"PLP roots are {', '.join('<plps:' + r + '>' for r in PLP_ROOTS)}",
        )
    return d
