"""Bounds on what a model may grow to, checked before the work that would grow it.

A hostile or mistaken model file can nest a condition hundreds deep (every tree walk in the
pipeline is recursive) or give an action six extra location parameters (millions of ground
actions). Readers and grounding measure first — iteratively, in time linear in the lifted model —
and refuse with the file and line, the size the model would reach, and how to raise the limit.

A limit is raised per call (``read_plp_folder(path, limits=Limits(max_ground_actions=...))``,
also through ``load_model``) or, for the command line, by the environment variable named in the
error (``ROSPOMDP_MAX_GROUND_ACTIONS=2000000 rospomdp run ...``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

from rospomdp.errors import ModelError, SourceRef
from rospomdp.model.expr import Agg, Expr

if TYPE_CHECKING:
    from rospomdp.model.pomdp import Model

#: environment variable of each limit
ENV = {
    "max_depth": "ROSPOMDP_MAX_DEPTH",
    "max_ground_actions": "ROSPOMDP_MAX_GROUND_ACTIONS",
    "max_ground_fluents": "ROSPOMDP_MAX_GROUND_FLUENTS",
    "max_expr_size": "ROSPOMDP_MAX_EXPR_SIZE",
}


@dataclass(frozen=True)
class Limits:
    """How large a model may be.

    ``max_depth``: nesting of one expression (and of XML elements); every walk of an expression
    is recursive, so this keeps them far from Python's recursion limit. ``max_ground_actions``:
    ground actions before pruning (each is evaluated once while grounding). ``max_ground_fluents``:
    ground fluents of each kind (the state vector's length, observations, intermediates,
    constants).
    ``max_expr_size``: nodes of one expression with every aggregate expanded over its objects.
    """

    max_depth: int = 150
    max_ground_actions: int = 100_000
    max_ground_fluents: int = 200_000
    max_expr_size: int = 1_000_000

    @classmethod
    def from_env(cls) -> Limits:
        """The defaults, each overridden by its ``ROSPOMDP_MAX_*`` environment variable."""
        values: dict[str, int] = {}
        for f in fields(cls):
            text = os.environ.get(ENV[f.name])
            if text is None:
                continue
            try:
                values[f.name] = int(text)
            except ValueError:
                raise ModelError(
                    f"{ENV[f.name]}={text!r} is not an integer", hint="give a whole number"
                ) from None
        return cls(**values)

    def exceeded(self, what: str, size: int, limit_name: str, src: SourceRef | None) -> ModelError:
        """The error for ``what`` reaching ``size`` above the limit ``limit_name``."""
        limit = getattr(self, limit_name)
        return ModelError(
            f"{what} would reach {size:,}, above the limit of {limit:,}",
            src,
            f"raise it with {ENV[limit_name]}={max(size, limit + 1)} in the environment "
            f"or pass limits=Limits({limit_name}=...) from rospomdp.model.limits",
        )


def resolve(limits: Limits | None) -> Limits:
    return Limits.from_env() if limits is None else limits


def depth(e: Expr) -> int:
    """Nesting depth of ``e`` (a leaf is 1), computed without recursion."""
    best = 0
    stack: list[tuple[Expr, int]] = [(e, 1)]
    while stack:
        node, d = stack.pop()
        best = max(best, d)
        stack.extend((c, d + 1) for c in node.children())
    return best


def expanded_size(e: Expr, model: Model) -> int:
    """Nodes of ``e`` with every aggregate repeated once per tuple of its objects (no recursion;
    shared subtrees counted each time, as every walk visits them)."""
    total = 0
    stack: list[tuple[Expr, int]] = [(e, 1)]
    while stack:
        node, mult = stack.pop()
        total += mult
        if isinstance(node, Agg):
            n = math.prod(len(model.types[t].objects) for _, t in node.vars if t in model.types)
            mult *= max(n, 1)
        stack.extend((c, mult) for c in node.children())
    return total


def model_expressions(model: Model) -> Iterator[tuple[str, Expr, SourceRef | None]]:
    """Every expression of ``model``: (what it is, the expression, where it was read)."""
    for f in model.fluents.values():
        if f.cpf is not None:
            yield f"the CPF of '{f.name}'", f.cpf.expr, f.cpf.src or f.src
    for a in model.actions.values():
        yield f"the precondition of '{a.name}'", a.precondition, a.src
    yield "the reward", model.reward, model.src
    if model.goal is not None:
        yield "the goal", model.goal.condition, model.goal.src or model.src
    if model.terminal is not None:
        yield "the termination condition", model.terminal, model.src


def _src(e: Expr, fallback: SourceRef | None) -> SourceRef | None:
    return getattr(e, "src", None) or fallback


def check_limits(model: Model, limits: Limits | None = None) -> None:
    """Raise ``ModelError`` if grounding ``model`` (or walking its expressions) would pass a
    limit. Linear in the lifted model; nothing is grounded."""
    lim = resolve(limits)
    kinds: dict[str, int] = {}
    for f in model.fluents.values():
        n = math.prod(len(model.types[t].objects) for t in f.params if t in model.types)
        kinds[f.kind] = kinds.get(f.kind, 0) + n
        if kinds[f.kind] > lim.max_ground_fluents:
            raise lim.exceeded(
                f"the number of ground {f.kind} fluents (with {n:,} of '{f.name}')",
                kinds[f.kind],
                "max_ground_fluents",
                f.src or model.src,
            )
    total = 0
    for a in model.actions.values():
        n = math.prod(len(model.types[t].objects) for _, t in a.params if t in model.types)
        total += n
        if total > lim.max_ground_actions:
            raise lim.exceeded(
                f"the number of ground actions before pruning (with {n:,} of '{a.name}')",
                total,
                "max_ground_actions",
                a.src or model.src,
            )
    for what, e, src in model_expressions(model):
        d = depth(e)
        if d > lim.max_depth:
            raise lim.exceeded(f"the nesting depth of {what}", d, "max_depth", _src(e, src))
        n = expanded_size(e, model)
        if n > lim.max_expr_size:
            raise lim.exceeded(
                f"the size of {what} expanded over its objects", n, "max_expr_size", _src(e, src)
            )
