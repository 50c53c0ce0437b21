"""A simulated world: a true state stepped by the compiled model, behind the Executor interface.

The true state is sampled from the initial belief, or fixed to option N of the model's first
initial ``choice`` (``--world N``: the paper's world 1 = can at the corridor, world 2 = can
outside lab 211), or given outright.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from rospomdp.compile.rng import seed_stream
from rospomdp.errors import RospomdpError
from rospomdp.execution.executor import ActionCall, Outcome
from rospomdp.model.interpreter import sample_initial_state, state_to_array
from rospomdp.model.pomdp import InitialBelief, Model


def world_model(model: Model, world: int | None) -> Model:
    """The model with its first initial choice fixed to option ``world`` (1-based)."""
    if world is None:
        return model
    choices = model.initial.choices
    if not choices:
        raise RospomdpError(
            "--world needs a model whose initial state has a choice; this one has none"
        )
    options = choices[0].options
    if not 1 <= world <= len(options):
        raise RospomdpError(
            f"--world {world}: the initial choice has {len(options)} option(s), "
            f"pick 1..{len(options)}"
        )
    fixed = replace(choices[0], options=(replace(options[world - 1], weight=1.0),))
    init = InitialBelief(model.initial.facts, (fixed, *choices[1:]), model.initial.bernoulli)
    return replace(model, initial=init)


def world_labels(model: Model) -> list[str]:
    """A short label for each option of the first initial choice (for summaries)."""
    if not model.initial.choices:
        return []
    out = []
    for i, opt in enumerate(model.initial.choices[0].options, 1):
        facts = ", ".join(f"{a.fluent}({','.join(a.args)})" for a in opt.assignments if a.value)
        out.append(opt.label or f"world {i}: {facts} (p={opt.weight:g})")
    return out


class SimulatedWorld:
    """Executes actions by stepping a hidden true state with the compiled model."""

    def __init__(
        self, compiled: Any, seed: int, world: int | None = None, state: np.ndarray | None = None
    ):
        self.compiled = compiled
        self.rng = seed_stream(seed, 0x5EED)
        if state is None:
            m = world_model(compiled.model, world)
            state = state_to_array(m, sample_initial_state(m, np.random.default_rng(seed)))
        self.state = np.ascontiguousarray(state, dtype=np.int64)
        self._out = np.empty_like(self.state)
        self.done = False
        self.index = {name: i for i, name in enumerate(compiled.action_names)}

    def execute(self, call: ActionCall, timeout: float | None = None) -> Outcome:
        t0 = time.perf_counter()
        a = self.index.get(call.name)
        if a is None:
            return Outcome(None, 0.0, "error", f"unknown action {call.name}")
        obs, reward, done = self.compiled.step(self.state, a, self._out, self.rng)
        self.state, self._out = self._out, self.state
        self.done = bool(done)
        try:
            symbol = self.compiled.obs_symbol(a, int(obs))
        except RospomdpError:  # a hashed observation id has no symbol: pass the id itself
            symbol = f"#{int(obs)}"
        return Outcome(
            symbol,
            time.perf_counter() - t0,
            "ok",
            reward=float(reward),
            done=bool(done),
            extra={"world_state": self.state.tolist(), "obs_id": int(obs)},
        )

    def close(self) -> None:
        pass
