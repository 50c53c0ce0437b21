"""The ROS-POMDP probabilistic initial state: a separate domain run once to sample the start.

ROS-POMDP ships, next to the main domain, an "initial state" domain + instance whose interm
fluents draw a categorical choice (``opt = Discrete(enum_level, @opt1 : 0.37, ...)``) and
whose state CPFs set the start state by ``switch (opt)``. We lower it exactly: enumerate every
joint value of the interm fluents drawn from constant-probability Bernoulli/Discrete, evaluate
the (otherwise deterministic) state CPFs once per value, and merge equal outcomes into one
``Choice`` of the main model's initial belief. A state fluent drawn directly by its own CPF
(``good'(?r) = Bernoulli(0.5)``) that nothing else reads is independent of the rest: it becomes
its own Bernoulli fact (or choice) instead of a factor of the enumeration.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Collection
from dataclasses import replace
from pathlib import Path

import numpy as np

from rospomdp.errors import ModelError, SourceRef
from rospomdp.model.expr import Bernoulli, Const, Discrete, Expr, Fluent, Obj, is_stochastic
from rospomdp.model.limits import model_expressions
from rospomdp.model.pomdp import (
    Assignment,
    BernoulliFact,
    Choice,
    ChoiceOption,
    GroundKey,
    InitialBelief,
    Model,
)
from rospomdp.model.simplify import partial_eval

log = logging.getLogger(__name__)

MAX_OUTCOMES = 100_000


class _NoRandom(np.random.Generator):
    """A generator that refuses to be used: the state CPFs must not draw on their own."""

    def __init__(self, src: SourceRef | None):
        super().__init__(np.random.PCG64(0))
        self.src = src

    def _fail(self, *a: object, **k: object) -> float:
        raise ModelError(
            "the initial-state domain draws a random value outside its "
            "Discrete/Bernoulli interm-fluents; only those are enumerated",
            self.src,
        )

    random = normal = uniform = _fail  # type: ignore[assignment]


def _support(model: Model, name: str) -> list[tuple[object, float]] | None:
    """Values and probabilities of an interm fluent drawn with constant probabilities."""
    f = model.fluents[name]
    if f.cpf is None or f.params:
        return None
    if not is_stochastic(f.cpf.expr):
        return None
    return _draw(model, partial_eval(f.cpf.expr, model, {}))


def _draw(model: Model, e: Expr) -> list[tuple[object, float]] | None:
    """The (value, probability) support of ``e`` if it is one Bernoulli or Discrete draw with
    constant probabilities and values; None otherwise."""
    if isinstance(e, Const):  # a draw that folded to one value (Discrete(@a : 1.0))
        return [(e.value, 1.0)]
    if isinstance(e, Bernoulli) and isinstance(e.p, Const):
        q = float(e.p.value)
        return [(True, q), (False, 1.0 - q)]
    if isinstance(e, Discrete):
        out: list[tuple[object, float]] = []
        for v, p in e.outcomes:
            if not isinstance(p, Const):
                return None
            if isinstance(v, Obj):
                out.append((model.types[v.type].index(v.name), float(p.value)))
            elif isinstance(v, Const):
                out.append((v.value, float(p.value)))
            else:
                return None
        return out
    return None


def direct_draws(init: Model) -> dict[GroundKey, list[tuple[object, float]]]:
    """Ground state fluents whose init CPF is itself one constant-probability draw
    (``good'(?r) = Bernoulli(0.5)``) and that no other CPF reads: each is independent of every
    other start fact, so it becomes its own fact of the belief instead of a factor of the
    enumeration (k such coins would be 2^k joint worlds)."""
    read = {  # fluents whose drawn (primed) value another expression reads
        n.name
        for _, e, _ in model_expressions(init)
        for n in e.walk()
        if isinstance(n, Fluent) and n.primed
    }
    out: dict[GroundKey, list[tuple[object, float]]] = {}
    for key in init.grounding.state.keys:
        f = init.fluents[key[0]]
        if f.cpf is None or f.name in read:
            continue
        if not is_stochastic(f.cpf.expr):
            continue
        e = partial_eval(f.cpf.expr, init, dict(zip(f.cpf.vars, key[1], strict=True)))
        support = _draw(init, e)
        if support is not None:
            out[key] = support
    return out


def outcomes(init: Model, independent: Collection[GroundKey] = ()) -> list[tuple[float, dict, str]]:
    """Every start state the initial-state domain can produce: (probability, state, label).
    The ``independent`` keys (see ``direct_draws``) are left out of the states."""
    from rospomdp.model import interpreter as it

    drawn = {
        n: s
        for n in init.fluents
        if init.fluents[n].kind == "interm" and (s := _support(init, n)) is not None
    }
    total = 1
    for s in drawn.values():
        total *= len(s)
    if total > MAX_OUTCOMES:
        raise ModelError(
            f"the initial-state domain has {total} joint outcomes (more than {MAX_OUTCOMES})",
            init.src,
        )
    base = it.default_state(init)
    for a in init.initial.facts:
        base[it._key(init, a.fluent, a.args)] = a.value
    out: list[tuple[float, dict, str]] = []
    skip = set(independent)
    names = list(drawn)
    for combo in itertools.product(*(drawn[n] for n in names)):
        prob = float(np.prod([p for _, p in combo])) if combo else 1.0
        if prob <= 0:
            continue
        ctx = it._Step(init, base, None, _NoRandom(init.src))
        for n, (v, _) in zip(names, combo, strict=True):
            ctx.memo[(False, (n, ()))] = v  # type: ignore[assignment]
        state = {
            k: ctx.fluent(k[0], k[1], True) for k in init.grounding.state.keys if k not in skip
        }
        label = ",".join(
            f"{n}={_label(init, n, v)}" for n, (v, _) in zip(names, combo, strict=True)
        )
        out.append((prob, state, label))
    return out


def _label(model: Model, name: str, v: object) -> str:
    rng = model.fluents[name].range
    if rng in model.types:
        return model.types[rng].objects[int(v)]  # type: ignore[call-overload]
    return str(v).lower()


def lower_initial_state(model: Model, init: Model, init_path: Path) -> Model:
    """``model`` with its initial belief replaced by the one the init domain ``init`` (read
    from ``init_path`` by the reader) samples."""
    from rospomdp.model import interpreter as it

    where = SourceRef(str(init_path))
    for name, f in init.fluents.items():
        if f.kind == "state":
            g = model.fluents.get(name)
            if g is None or g.kind != "state" or g.params != f.params or g.range != f.range:
                raise ModelError(
                    f"state fluent '{name}' of the initial-state domain does not "
                    "match a state fluent of the main domain",
                    f.src or where,
                )
    for t, td in init.types.items():
        if t in model.types and model.types[t].objects != td.objects:
            raise ModelError(
                f"type '{t}' has other objects in the initial-state instance", td.src or where
            )
    # base of the main model: its defaults, then the init instance's facts
    facts = tuple(init.initial.facts)
    probe = replace(model, initial=InitialBelief(facts))
    base = it.default_state(probe)
    for a in facts:
        base[it._key(probe, a.fluent, a.args)] = a.value
    draws = direct_draws(init)
    merged: dict[tuple, tuple[float, list[str], dict]] = {}
    for p, state, label in outcomes(init, draws):
        diff = {k: v for k, v in state.items() if base.get(k) != v}
        key = tuple(sorted(diff.items()))
        q, labels, _ = merged.get(key, (0.0, [], diff))
        merged[key] = (q + p, labels + [label], diff)
    options = []
    for q, labels, diff in merged.values():
        assigns = tuple(
            Assignment(
                k[0],
                tuple(
                    model.types[t].objects[i]
                    for t, i in zip(model.fluents[k[0]].params, k[1], strict=True)
                ),
                v,
                where,
            )
            for k, v in sorted(diff.items())
        )
        options.append(ChoiceOption(q, assigns, "|".join(labels), where))
    if len(options) == 1:
        facts = facts + options[0].assignments
        choices: tuple[Choice, ...] = ()
    else:
        choices = (Choice(tuple(options), where),)
    bernoulli: list[BernoulliFact] = []
    for gk, support in draws.items():
        f = init.fluents[gk[0]]
        args = tuple(model.types[t].objects[i] for t, i in zip(f.params, gk[1], strict=True))
        src = f.cpf.src if f.cpf is not None else where
        if f.range == "bool":
            p_true = sum(q for v, q in support if v)
            bernoulli.append(BernoulliFact(gk[0], args, p_true, src))
        else:
            opts = tuple(
                ChoiceOption(
                    q,
                    (Assignment(gk[0], args, v, src),),  # type: ignore[arg-type]
                    f"{gk[0]}={_label(init, gk[0], v)}",
                    src,
                )  # type: ignore[arg-type]
                for v, q in support
                if q > 0
            )
            choices = choices + (Choice(opts, src),)
    if model.initial.facts:
        log.info(
            "%s: the start state comes from the initial-state domain %s; the instance's "
            "init-state is not used",
            model.src,
            init_path,
        )
    return replace(
        model,
        initial=InitialBelief(facts, choices, tuple(bernoulli) + model.initial.bernoulli),
        sources=model.sources + init.sources,
    )
