"""The probability parameters of a model that episode logs can teach, and where each is written.

A *parameter* is a categorical distribution ``theta`` (two categories for a Bernoulli) whose
categories are drawn somewhere in the model's CPFs. Each draw site is tied to one parameter and
maps its outcomes onto the parameter's categories:

* PLP Achieve ``success_probability`` (each ``conditional_probability`` its own parameter):
  the Bernoulli of ``success_<plp>``, categories (success, failure);
* PLP Observe ``failure_to_observe_probability``: the same Bernoulli, shown as P(failure);
* PLP Observe ``probability_given_observed_value``: the two Discretes of ``obsrv_<plp>`` (the
  observed predicate true / false) share one parameter (correct, incorrect), the symmetric
  noise of the model;
* any other Bernoulli whose probability is a literal (or an if/else chain of literals) and any
  Discrete whose probabilities are all literals (RDDL models): a parameter per literal / per
  Discrete.

Literals 0 and 1 are structure, not parameters. Failure modes are documentation only in the
model (the observation does not say which mode failed), so they are listed as not learnable.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rospomdp.errors import SourceRef
from rospomdp.model.expr import Bernoulli, Const, Discrete, Expr, If, Obj, to_text
from rospomdp.model.pomdp import Model


@dataclass
class Edit:
    """Where a parameter's literal is written: from ``line`` of ``file``, the first
    ``<probability value=...>`` after the element ``anchor``; ``category`` is the category
    whose probability the literal holds."""

    file: str
    line: int
    anchor: str
    category: int


@dataclass
class Param:
    name: str
    categories: tuple[str, ...]
    values: tuple[float, ...]  # the model's current probabilities, one per category
    #: the category whose probability the report shows (a Bernoulli: one row)
    shown: int = 0
    src: SourceRef | None = None
    edit: Edit | None = None
    note: str = ""


@dataclass
class ParamSet:
    params: list[Param] = field(default_factory=list)
    #: id(Const literal of a Bernoulli) -> parameter index (True = category 0, False = 1)
    bernoulli: dict[int, int] = field(default_factory=dict)
    #: id(Discrete node) -> (parameter index, category of each outcome)
    discrete: dict[int, tuple[int, tuple[int, ...]]] = field(default_factory=dict)
    #: what looks like a parameter but is not learned, and why
    not_learned: list[tuple[str, str]] = field(default_factory=list)
    #: the nodes each parameter's literals sit in (for writing RDDL back)
    keep: list[Expr] = field(default_factory=list)

    def add(self, p: Param) -> int:
        self.params.append(p)
        return len(self.params) - 1

    @property
    def offsets(self) -> list[int]:
        out, k = [], 0
        for p in self.params:
            out.append(k)
            k += len(p.categories)
        return out

    @property
    def size(self) -> int:
        return sum(len(p.categories) for p in self.params)


def _is_param_value(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and 0.0 < float(v) < 1.0


def _leaves(e: Expr) -> list[Const] | None:
    """The literal leaves of an if/else chain of literals, or None if ``e`` is not one."""
    if isinstance(e, Const):
        return [e]
    if isinstance(e, If):
        a, b = _leaves(e.then), _leaves(e.else_)
        return None if a is None or b is None else a + b
    return None


def find_params(model: Model, documents: list | None = None) -> ParamSet:
    """Every learnable parameter of ``model``; ``documents`` (a PLP folder's) name them."""
    ps = ParamSet()
    if documents is not None:
        _plp_params(model, documents, ps)
    _generic_params(model, ps)
    return ps


def _plp_params(model: Model, documents: list, ps: ParamSet) -> None:
    for d in documents:
        kind = getattr(d, "kind", None)
        if kind not in ("achieve", "observe"):
            continue
        succ = model.fluents.get(f"success_{d.name}")
        if succ is None or succ.cpf is None:
            continue
        bern = next((n for n in succ.cpf.expr.walk() if isinstance(n, Bernoulli)), None)
        leaves = _leaves(bern.p) if bern is not None else None
        if bern is None or leaves is None:
            ps.not_learned.append((f"{d.name}: success", "its probability is not a literal"))
            continue
        if kind == "achieve" and d.success_probability is not None:
            spec, tag, shown = d.success_probability, "success_probability", 0
        elif kind == "achieve":
            spec, tag, shown = d.general_failure_probability, "general_failure_probability", 1
        else:
            spec, tag, shown = d.failure_to_observe, "failure_to_observe_probability", 1
        cats = ("success", "failure")
        if spec.value is not None:
            entries = [(leaves[0], spec.src, tag, "")]
        else:  # conditional: one parameter per entry, the chain's last literal is "none holds"
            entries = [
                (leaf, src, "conditional_probability", f" [{i + 1}] {src.construct}")
                for i, (leaf, (_c, _v, src)) in enumerate(
                    zip(leaves, spec.conditional, strict=False)
                )
            ]
        for leaf, src, anchor, suffix in entries:
            if not _is_param_value(leaf.value):
                ps.not_learned.append((f"{d.name}.{tag}{suffix}", f"fixed at {leaf.value}"))
                ps.bernoulli[id(leaf)] = -1
                continue
            p = float(leaf.value)
            ps.bernoulli[id(leaf)] = ps.add(
                Param(
                    f"{d.name}.{tag}{suffix}",
                    cats,
                    (p, 1.0 - p),
                    shown,
                    src,
                    Edit(src.file, src.line or 1, anchor, shown),
                )
            )
        for fm in getattr(d, "failure_modes", ()):
            ps.not_learned.append(
                (
                    f"{d.name}.failure_mode {fm.description or to_text_cond(fm)}",
                    "failure modes are documentation only: the observation does not say which "
                    "mode failed",
                )
            )
        if kind == "observe":
            _observe_param(model, d, ps)


def to_text_cond(fm: object) -> str:
    src = getattr(fm, "src", None)
    return str(src.construct) if src is not None else ""


def _observe_param(model: Model, d: object, ps: ParamSet) -> None:
    name = getattr(d, "name", "")
    obs = model.fluents.get(f"obsrv_{name}")
    spec = getattr(d, "correct_observation", None)
    tag = "probability_given_observed_value"
    if obs is None or obs.cpf is None or spec is None:
        return
    inner = next(
        (
            n
            for n in obs.cpf.expr.walk()
            if isinstance(n, If) and isinstance(n.then, Discrete) and isinstance(n.else_, Discrete)
        ),
        None,
    )
    if inner is None or spec.value is None:
        ps.not_learned.append((f"{name}.{tag}", "conditional: not learned"))
        for n in obs.cpf.expr.walk():
            if isinstance(n, Discrete):
                ps.discrete[id(n)] = (-1, ())
        return
    q = float(spec.value)
    if not _is_param_value(q):
        ps.not_learned.append((f"{name}.{tag}", f"fixed at {q}"))
        ps.discrete[id(inner.then)] = (-1, ())
        ps.discrete[id(inner.else_)] = (-1, ())
        return
    pid = ps.add(
        Param(
            f"{name}.{tag}",
            ("correct", "incorrect"),
            (q, 1.0 - q),
            0,
            spec.src,
            Edit(spec.src.file, spec.src.line or 1, tag, 0),
        )
    )
    for node, correct in ((inner.then, "observed_true"), (inner.else_, "observed_false")):
        assert isinstance(node, Discrete)
        cats = tuple(
            0 if isinstance(v, Obj) and v.name == correct else 1 for v, _p in node.outcomes
        )
        ps.discrete[id(node)] = (pid, cats)


def _generic_params(model: Model, ps: ParamSet) -> None:
    for f in model.fluents.values():
        if f.cpf is None or f.kind not in ("state", "interm", "observ"):
            continue
        k = 0
        for n in f.cpf.expr.walk():
            if isinstance(n, Bernoulli):
                for leaf in _leaves(n.p) or []:
                    if id(leaf) in ps.bernoulli or not _is_param_value(leaf.value):
                        continue
                    k += 1
                    p = float(leaf.value)
                    ps.bernoulli[id(leaf)] = ps.add(
                        Param(
                            f"{f.name}: Bernoulli #{k} ({p:g})",
                            ("true", "false"),
                            (p, 1.0 - p),
                            0,
                            f.cpf.src,
                        )
                    )
                    ps.keep.append(leaf)
            elif isinstance(n, Discrete) and id(n) not in ps.discrete:
                probs = [p for _v, p in n.outcomes]
                if not all(isinstance(p, Const) for p in probs):
                    continue
                vals = tuple(float(p.value) for p in probs)  # type: ignore[attr-defined]
                if all(v in (0.0, 1.0) for v in vals):
                    continue
                k += 1
                ps.discrete[id(n)] = (
                    ps.add(
                        Param(
                            f"{f.name}: Discrete #{k}",
                            tuple(to_text(v) for v, _p in n.outcomes),
                            vals,
                            0,
                            f.cpf.src,
                        )
                    ),
                    tuple(range(len(vals))),
                )
                ps.keep.append(n)


def plp_folder(path: str | Path) -> bool:
    from rospomdp.io.loader import model_kind

    return model_kind(path) == "plp"
