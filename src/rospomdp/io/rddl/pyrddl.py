"""pyRDDLGym's own simulator on a model's RDDL files, driven with our states and actions.

The reference for differential tests (same state, same ground action -> compare the
distributions) and the baseline of ``benchmarks/rddl.py``. States are our ground-key dicts;
pyRDDLGym keeps one tensor per fluent, indexed by the same object indices.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rospomdp.io.rddl.reader import find_sources, parse_sources
from rospomdp.model.pomdp import GroundAction, GroundKey, Model, Value


class PyRDDLSim:
    """``RDDLSimulator`` of one RDDL domain + instance, stepped from states we set."""

    def __init__(self, path: str | Path, instance: str | int | None = None, seed: int = 0):
        from pyRDDLGym.core.simulator import RDDLSimulator

        self.lifted = parse_sources(find_sources(path, instance))
        with contextlib.redirect_stdout(io.StringIO()):
            self.sim = RDDLSimulator(
                self.lifted,
                rng=np.random.default_rng(seed),
                keep_tensors=True,
                objects_as_strings=False,
            )
        self.sim.reset()
        self._noop = {k: np.copy(v) for k, v in self.sim.noop_actions.items()}
        self._base = {
            k: (np.copy(v) if isinstance(v, np.ndarray) else v) for k, v in self.sim.subs.items()
        }

    def seed(self, seed: int) -> None:
        self.sim.seed(seed)

    def actions_for(self, a: GroundAction | None) -> dict[str, Any]:
        acts = {k: np.copy(v) for k, v in self._noop.items()}
        if a is not None and a.schema in acts:
            t = acts[a.schema]
            if np.ndim(t) == 0:
                acts[a.schema] = np.asarray(True)
            else:
                t[tuple(a.args)] = True
        return acts

    def set_state(self, state: Mapping[GroundKey, Value]) -> None:
        subs = self.sim.subs
        for k, v in self._base.items():
            subs[k] = np.copy(v) if isinstance(v, np.ndarray) else v
        for (name, args), v in state.items():
            cur = subs[name]
            if np.ndim(cur) == 0:
                subs[name] = np.asarray(v, dtype=np.asarray(cur).dtype)
            else:
                cur[tuple(args)] = v

    def step(
        self, model: Model, state: Mapping[GroundKey, Value], action: GroundAction | None
    ) -> tuple[dict[GroundKey, Value], tuple, float, bool]:
        """From ``state`` execute ``action`` (None or the no-op: every action fluent false)."""
        self.set_state(state)
        acts = self.actions_for(
            None if action is None or action.schema not in self._noop else action
        )
        obs, reward, done = self.sim.step(acts)
        g = model.grounding
        subs = self.sim.subs
        nxt = {k: _val(subs[k[0]], k[1]) for k in g.state.keys}
        o = tuple(_val(obs[k[0]], k[1]) for k in g.observ.keys) if g.observ.keys else ()
        return nxt, o, float(reward), bool(done)


def _val(t: Any, idx: tuple[int, ...]) -> Value:
    v = t[idx] if np.ndim(t) else t
    if isinstance(v, np.bool_ | bool):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    return float(v)
