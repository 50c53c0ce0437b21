"""The one model: a typed factored POMDP, its expression IR, checks and reference semantics."""

from rospomdp.model.check import check_model, find_faults
from rospomdp.model.expr import Expr
from rospomdp.model.ground import INVALID_OBS, Grounding
from rospomdp.model.pomdp import INVALID, ActionDef, FluentDef, GroundAction, Model, TypeDef

__all__ = [
    "INVALID",
    "INVALID_OBS",
    "ActionDef",
    "Expr",
    "FluentDef",
    "GroundAction",
    "Grounding",
    "Model",
    "TypeDef",
    "check_model",
    "find_faults",
]
