"""Hand-built models that exercise every construct the compiler lowers."""

from __future__ import annotations

from dataclasses import replace

from rospomdp.errors import SourceRef
from rospomdp.model.expr import (
    TRUE,
    Action,
    Agg,
    Bernoulli,
    Const,
    Discrete,
    Fluent,
    If,
    Normal,
    Obj,
    Op,
    Uniform,
    Var,
    and_,
    not_,
    or_,
)
from rospomdp.model.pomdp import (
    CPF,
    ActionDef,
    Assignment,
    BernoulliFact,
    Choice,
    ChoiceOption,
    FluentDef,
    Goal,
    InitialBelief,
    Model,
    TypeDef,
)


def sink_model(ok_p: float = 0.8, flaky: bool = False) -> Model:
    """A small network domain with RDDL-style global CPFs, an enum, a bounded int, sums,
    Discrete with state-dependent probabilities, Normal/Uniform, a parametric interm, PLP-style
    effects, a non-literal precondition (fallback path), a goal and a terminal condition."""
    src = SourceRef("sink.py", 1)
    c, d, x, y = Var("?c"), Var("?d"), Var("?x"), Var("?y")
    comps = ("c0", "c1", "c2")
    types = {
        "comp": TypeDef("comp", comps),
        "level": TypeDef("level", ("@low", "@mid", "@high"), enum=True),
    }
    lv = lambda n: Obj("level", n)  # noqa: E731
    down_neighbours = Agg(
        "sum", (("?d", "comp"),), and_(Fluent("link", (d, c)), not_(Fluent("up", (d,))))
    )
    indegree = Agg("sum", (("?d", "comp"),), Fluent("link", (d, c)))  # tabulated: constant
    hot = Op(">", (Fluent("heat"), Const(1)))
    fluents = {
        "link": FluentDef("link", ("comp", "comp"), "nonfluent"),
        "weight": FluentDef("weight", ("comp",), "nonfluent", range="real", default=1.0),
        "up": FluentDef(
            "up",
            ("comp",),
            "state",
            default=True,
            cpf=CPF(
                ("?c",),
                If(
                    Action("reboot", (c,)),
                    TRUE,
                    If(
                        Fluent("up", (c,)),
                        Bernoulli(
                            Op(
                                "-",
                                (
                                    Const(0.95),
                                    Op("/", (Op("*", (Const(0.2), down_neighbours)), indegree)),
                                ),
                            )
                        ),
                        Bernoulli(Const(0.05)),
                    ),
                ),
            ),
        ),
        "load": FluentDef(
            "load",
            ("comp",),
            "state",
            range="level",
            default=0,
            cpf=CPF(
                ("?c",),
                If(
                    Fluent("up", (c,)),
                    Discrete(
                        (
                            (lv("@low"), If(hot, Const(0.2), Const(0.5))),
                            (lv("@mid"), Const(0.3)),
                            (lv("@high"), If(hot, Const(0.5), Const(0.2))),
                        )
                    ),
                    lv("@low"),
                ),
            ),
        ),
        "heat": FluentDef(
            "heat",
            (),
            "state",
            range="int",
            default=0,
            bounds=(0, 3),
            cpf=CPF(
                (),
                If(
                    Action("cool", ()),
                    Op("max", (Op("-", (Fluent("heat"), Const(1))), Const(0))),
                    Op(
                        "min",
                        (
                            Op(
                                "+",
                                (
                                    Fluent("heat"),
                                    Fluent("surge"),
                                    If(
                                        Agg(
                                            "exists",
                                            (("?c", "comp"),),
                                            Op("==", (Fluent("load", (c,)), lv("@high"))),
                                        ),
                                        Const(1),
                                        Const(0),
                                    ),
                                ),
                            ),
                            Const(3),
                        ),
                    ),
                ),
            ),
        ),
        "probed": FluentDef(
            "probed",
            ("comp",),
            "state",
            cpf=CPF(
                ("?c",),
                If(
                    Agg(
                        "exists",
                        (("?x", "comp"), ("?y", "comp")),
                        and_(Action("probe", (x, y)), Op("==", (c, y)), Fluent("ok")),
                    ),
                    TRUE,
                    Fluent("probed", (c,)),
                ),
            ),
        ),
        "surge": FluentDef("surge", (), "interm", cpf=CPF((), Bernoulli(Const(0.1)))),
        "ok": FluentDef("ok", (), "interm", cpf=CPF((), Bernoulli(Const(ok_p)))),
        "noise": FluentDef(
            "noise", (), "interm", range="real", cpf=CPF((), Normal(Const(0.0), Const(1.0)))
        ),
        "u": FluentDef(
            "u", (), "interm", range="real", cpf=CPF((), Uniform(Const(0.0), Const(2.0)))
        ),
        "stress": FluentDef(
            "stress",
            ("comp",),
            "interm",
            range="int",
            cpf=CPF(
                ("?c",),
                Agg(
                    "sum",
                    (("?d", "comp"),),
                    Op("*", (Fluent("link", (d, c)), Fluent("load", (d,)))),
                ),
            ),
            level=1,
        ),
        "ping": FluentDef(
            "ping",
            ("comp",),
            "observ",
            cpf=CPF(
                ("?c",),
                If(Fluent("up", (c,), primed=True), Bernoulli(Const(0.9)), Bernoulli(Const(0.2))),
            ),
        ),
        "alarm": FluentDef(
            "alarm",
            (),
            "observ",
            cpf=CPF(
                (),
                or_(
                    Op(">=", (Fluent("stress", (Obj("comp", "c0"),)), Const(2))),
                    Op(">=", (Fluent("heat", primed=True), Const(3))),
                    Op("<", (Fluent("u"), Const(0.2))),
                    Op(">", (Fluent("noise"), Const(1.5))),
                ),
            ),
        ),
    }
    if flaky:  # a random parametric intermediate: compiled into an array (the NRT path)
        fluents["flaky"] = FluentDef(
            "flaky", ("comp",), "interm", cpf=CPF(("?c",), Bernoulli(Const(0.7)))
        )
        fluents["ping"] = replace(
            fluents["ping"],
            cpf=CPF(
                ("?c",),
                If(
                    and_(Fluent("up", (c,), primed=True), Fluent("flaky", (c,))),
                    Bernoulli(Const(0.9)),
                    Bernoulli(Const(0.2)),
                ),
            ),
        )
    actions = {
        "reboot": ActionDef("reboot", (("?c", "comp"),), not_(Fluent("up", (c,)))),
        "cool": ActionDef("cool", (), Op(">=", (Fluent("heat"), Const(1)))),
        "noop": ActionDef("noop", ()),
        "probe": ActionDef(
            "probe",
            (("?c", "comp"), ("?d", "comp")),
            and_(Fluent("link", (c, d)), Fluent("up", (c,))),
            observes=("alarm",),
        ),
    }
    reward = Op(
        "+",
        (
            Agg("sum", (("?c", "comp"),), Op("*", (Fluent("weight", (c,)), Fluent("up", (c,))))),
            Op("*", (Const(-2.0), Agg("exists", (("?c", "comp"),), Action("reboot", (c,))))),
            Op("*", (Const(-0.5), Fluent("heat"))),
        ),
    )
    ring = {("link", (i, (i + 1) % 3)): True for i in range(3)}
    ring[("link", (0, 2))] = True
    nonfluents = {**ring, ("weight", (0,)): 0.5, ("weight", (2,)): 2.0}
    initial = InitialBelief(
        facts=(Assignment("probed", ("c0",), True),),
        choices=(
            Choice(
                (
                    ChoiceOption(0.5, (Assignment("heat", (), 0),)),
                    ChoiceOption(0.3, (Assignment("heat", (), 1),)),
                    ChoiceOption(0.2, (Assignment("heat", (), 2), Assignment("load", ("c1",), 2))),
                )
            ),
        ),
        bernoulli=(BernoulliFact("up", ("c2",), 0.7), BernoulliFact("up", ("c1",), 0.9)),
    )
    return Model(
        "sink",
        types,
        fluents,
        actions,
        reward,
        initial,
        nonfluents,
        goal=Goal(Agg("forall", (("?c", "comp"),), Fluent("probed", (c,))), 10.0),
        terminal=and_(
            Op(">=", (Fluent("heat"), Const(3))), not_(Fluent("up", (Obj("comp", "c0"),)))
        ),
        horizon=20,
        discount=0.9,
        invalid_penalty=-7.0,
        src=src,
    )


def with_fluent(m: Model, f: FluentDef) -> Model:
    return replace(m, fluents={**m.fluents, f.name: f})
