"""A tiny hand-built model (find the can in one of two rooms) used by model-layer tests."""

from rospomdp.errors import SourceRef
from rospomdp.model.expr import (
    FALSE,
    TRUE,
    Action,
    Agg,
    Bernoulli,
    Const,
    Discrete,
    Fluent,
    If,
    Obj,
    Op,
    Var,
    and_,
)
from rospomdp.model.pomdp import (
    CPF,
    ActionDef,
    Assignment,
    Choice,
    ChoiceOption,
    FluentDef,
    Goal,
    InitialBelief,
    Model,
    TypeDef,
)


def toy_model(penalty: float = -50.0) -> Model:
    src = SourceRef("toy.py", 1)
    types = {
        "loc": TypeDef("loc", ("a", "b", "c")),
        "sense_obs": TypeDef("sense_obs", ("none", "seen", "unseen"), enum=True),
    }
    loc, x = Var("?l"), Var("?x")
    fluents = {
        "conn": FluentDef("conn", ("loc", "loc"), "nonfluent", src=src),
        "at": FluentDef(
            "at",
            ("loc",),
            "state",
            cpf=CPF(
                ("?x",),
                If(
                    and_(
                        Agg("exists", (("?l", "loc"),), Action("move", (Var("?l"),))), Fluent("ok")
                    ),
                    Agg(
                        "exists",
                        (("?l", "loc"),),
                        and_(Action("move", (Var("?l"),)), Op("==", (x, Var("?l")))),
                    ),
                    Fluent("at", (x,)),
                ),
            ),
        ),
        "can_at": FluentDef(
            "can_at",
            ("loc",),
            "state",
            cpf=CPF(
                ("?x",), If(and_(Action("pick", (x,)), Fluent("ok")), FALSE, Fluent("can_at", (x,)))
            ),
        ),
        "holding": FluentDef(
            "holding",
            (),
            "state",
            cpf=CPF(
                (),
                If(
                    and_(
                        Agg("exists", (("?l", "loc"),), Action("pick", (Var("?l"),))), Fluent("ok")
                    ),
                    TRUE,
                    Fluent("holding"),
                ),
            ),
        ),
        "ok": FluentDef("ok", (), "interm", cpf=CPF((), Bernoulli(Const(0.9)))),
        "seen": FluentDef(
            "seen",
            (),
            "observ",
            range="sense_obs",
            cpf=CPF(
                (),
                If(
                    Agg(
                        "exists",
                        (("?l", "loc"),),
                        and_(Action("sense", (Var("?l"),)), Fluent("can_at", (Var("?l"),))),
                    ),
                    Discrete(
                        (
                            (Obj("sense_obs", "seen"), Const(0.8)),
                            (Obj("sense_obs", "unseen"), Const(0.2)),
                        )
                    ),
                    If(
                        Agg("exists", (("?l", "loc"),), Action("sense", (Var("?l"),))),
                        Discrete(
                            (
                                (Obj("sense_obs", "seen"), Const(0.2)),
                                (Obj("sense_obs", "unseen"), Const(0.8)),
                            )
                        ),
                        Obj("sense_obs", "none"),
                    ),
                ),
            ),
        ),
    }
    actions = {
        "move": ActionDef(
            "move",
            (("?l", "loc"),),
            Agg(
                "exists",
                (("?x", "loc"),),
                and_(Fluent("at", (Var("?x"),)), Fluent("conn", (Var("?x"), loc))),
            ),
        ),
        "sense": ActionDef("sense", (("?l", "loc"),), Fluent("at", (loc,)), observes=("seen",)),
        "pick": ActionDef(
            "pick", (("?l", "loc"),), and_(Fluent("at", (loc,)), Fluent("can_at", (loc,)))
        ),
    }
    reward = Op(
        "+",
        (
            If(
                Agg("exists", (("?l", "loc"),), Action("move", (Var("?l"),))),
                Const(-1.0),
                Const(0.0),
            ),
            If(
                Agg("exists", (("?l", "loc"),), Action("sense", (Var("?l"),))),
                Const(-1.0),
                Const(0.0),
            ),
        ),
    )
    conn = {
        ("conn", (0, 1)): True,
        ("conn", (1, 0)): True,
        ("conn", (1, 2)): True,
        ("conn", (2, 1)): True,
    }
    initial = InitialBelief(
        facts=(Assignment("at", ("b",), True),),
        choices=(
            Choice(
                (
                    ChoiceOption(0.7, (Assignment("can_at", ("a",), True),)),
                    ChoiceOption(0.3, (Assignment("can_at", ("c",), True),)),
                )
            ),
        ),
    )
    return Model(
        "toy",
        types,
        fluents,
        actions,
        reward,
        initial,
        conn,
        goal=Goal(Fluent("holding"), 10.0),
        horizon=10,
        discount=0.95,
        invalid_penalty=penalty,
        src=src,
    )
