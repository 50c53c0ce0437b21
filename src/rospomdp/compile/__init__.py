"""rospomdp.compile: the model lowered to cached numba functions (see ``api`` for the contract)."""

from rospomdp.compile.compiled import CompiledModel, compile_model

__all__ = ["CompiledModel", "compile_model"]
