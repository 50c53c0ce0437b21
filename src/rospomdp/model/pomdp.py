"""The one model: a typed, factored POMDP that PLP and RDDL both lower into.

The model is lifted (fluent and action *schemas* with typed parameters, CPFs over variables)
so that it can be written back as RDDL and compiled per schema; ``Model.grounding`` gives the
ground view every solver needs (state layout, ground actions after pruning, observation layout).

Semantics of one step from state ``s`` with ground action ``a`` (see ``interpreter.step``):

1. If ``a``'s precondition is false in ``s`` the action is *invalid*: the state stays, the
   observation is ``INVALID`` and the reward is ``invalid_penalty``.
2. Otherwise intermediate fluents, then next-state fluents (a state fluent without a CPF keeps
   its value), then observation fluents are sampled from their CPFs (RDDL semantics: unprimed
   fluents read ``s``, primed ones read ``s'``).
3. The reward expression is evaluated; if the goal holds in ``s'`` its reward is added and the
   episode ends; it also ends when ``terminal`` holds in ``s'``.
"""

from __future__ import annotations

import hashlib
import itertools
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Literal

from rospomdp.errors import SourceRef
from rospomdp.model.expr import TRUE, Expr

# the ground view's names, defined in ground.py and re-exported here
from rospomdp.model.ground import INVALID, GroundAction, GroundKey  # noqa: F401

if TYPE_CHECKING:
    from rospomdp.model.ground import Grounding


FluentKind = Literal["state", "nonfluent", "interm", "observ"]
Value = bool | int | float

BASIC_RANGES = ("bool", "int", "real")


@dataclass(frozen=True)
class TypeDef:
    """An object type (``discrete_location``) or an enum (RDDL ``@low, @high``)."""

    name: str
    objects: tuple[str, ...]
    enum: bool = False
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def index(self, obj: str) -> int:
        return self.objects.index(obj)


@dataclass(frozen=True)
class CPF:
    """A fluent's defining expression; ``vars`` name the fluent's parameters inside ``expr``."""

    vars: tuple[str, ...]
    expr: Expr
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class FluentDef:
    """A fluent schema. ``range`` is bool, int, real, or the name of an enum/object type.

    ``bounds`` (inclusive) are known only for bounded ints; ``cpf`` is None for non-fluents and
    for state fluents that no action changes.
    """

    name: str
    params: tuple[str, ...]
    kind: FluentKind
    range: str = "bool"
    default: Value = False
    cpf: CPF | None = None
    bounds: tuple[int, int] | None = None
    level: int = 1
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class ActionDef:
    """An action schema: typed parameters and a precondition over them and the state.

    ``observes`` names the observation fluents whose values form this action's observation
    symbols (PLP: its own ``obsrv_<name>``); None means every observation fluent (RDDL).
    ``meta`` keeps front-end facts that do not change the semantics (PLP kind, cost, runtime).
    """

    name: str
    params: tuple[tuple[str, str], ...]  # (variable, type)
    precondition: Expr = TRUE
    observes: tuple[str, ...] | None = None
    meta: tuple[tuple[str, str], ...] = ()
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Assignment:
    """One ground fact of the initial belief: fluent name, argument object names, value."""

    fluent: str
    args: tuple[str, ...]
    value: Value
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class ChoiceOption:
    weight: float
    assignments: tuple[Assignment, ...]
    label: str = ""
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Choice:
    """Exactly one option's bundle of assignments holds, with the option's probability."""

    options: tuple[ChoiceOption, ...]
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class BernoulliFact:
    """``fluent(args)`` is true with probability ``p`` (independently)."""

    fluent: str
    args: tuple[str, ...]
    p: float
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class InitialBelief:
    """A sampler description: facts, then each choice, then each Bernoulli fact, applied over
    the fluents' defaults."""

    facts: tuple[Assignment, ...] = ()
    choices: tuple[Choice, ...] = ()
    bernoulli: tuple[BernoulliFact, ...] = ()


@dataclass(frozen=True)
class Goal:
    """Reaching ``condition`` pays ``reward`` once and ends the episode."""

    condition: Expr
    reward: float = 0.0
    src: SourceRef | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Model:
    """The whole POMDP. Plain data: build it with a reader, check it with ``check_model``."""

    name: str
    types: dict[str, TypeDef]
    fluents: dict[str, FluentDef]
    actions: dict[str, ActionDef]
    reward: Expr
    initial: InitialBelief
    nonfluent_values: dict[GroundKey, Value] = field(default_factory=dict)
    goal: Goal | None = None
    terminal: Expr | None = None
    horizon: int = 40
    discount: float = 0.95
    invalid_penalty: float = -400.0
    #: the step limit of an episode; None = ``horizon`` (RDDL, where the horizon is the episode
    #: length). PLP models set 100: their horizon is the planning depth.
    episode_steps: int | None = None
    sources: tuple[str, ...] = ()
    #: what the reader wants the user to know (documentation-only parts, readings of quirks)
    notes: tuple[str, ...] = field(default=(), compare=False)
    src: SourceRef | None = field(default=None, compare=False, repr=False)

    def __repr__(self) -> str:
        """One line of sizes (the dataclass repr would print every expression)."""
        counts = {k: len(self.fluents_of(k)) for k in ("state", "observ")}  # type: ignore[arg-type]
        try:
            g = self.grounding
            ground = f"{g.state.size} ground state fluents, {len(g.actions)} ground actions, "
        except Exception:  # a model too broken to ground still gets a repr
            ground = ""
        goal = "a goal" if self.goal is not None else "no goal"
        return (
            f"Model({self.name!r}: {counts['state']} state / {counts['observ']} observation "
            f"fluent schemas, {len(self.actions)} action schemas, {ground}{goal}, "
            f"horizon {self.horizon}, discount {self.discount:g})"
        )

    # ---- ground view -------------------------------------------------------------------
    def objects(self, type_name: str) -> tuple[str, ...]:
        return self.types[type_name].objects

    def ground_args(self, param_types: tuple[str, ...]) -> Iterator[tuple[int, ...]]:
        """Every argument tuple (object indices) for the given parameter types."""
        return itertools.product(*(range(len(self.types[t].objects)) for t in param_types))

    def fluents_of(self, kind: FluentKind) -> list[FluentDef]:
        return [f for f in self.fluents.values() if f.kind == kind]

    @cached_property
    def grounding(self) -> Grounding:
        from rospomdp.model.ground import ground

        return ground(self)

    @cached_property
    def content_hash(self) -> str:
        """A hash of the model's meaning (not of its file names or line numbers)."""
        text = repr(
            (
                sorted((k, v) for k, v in self.types.items()),
                sorted(self.fluents.items()),
                sorted(self.actions.items()),
                self.reward,
                self.initial,
                sorted(self.nonfluent_values.items()),
                self.goal,
                self.terminal,
                self.horizon,
                self.discount,
                self.invalid_penalty,
                self.episode_steps,
            )
        )
        return hashlib.sha256(text.encode()).hexdigest()[:20]
