"""A leaf value derived from the model itself: the fully observable MDP's finite-horizon value.

The states reachable from the belief's particles are enumerated by breadth-first search with
the model's own ``step`` (every legal action, ``samples`` draws each, so stochastic outcomes are
estimated by their empirical frequencies; equal outcomes are merged, so a deterministic action
costs one transition), then value iteration gives ``V[i, h]``, the best
expected discounted return in ``h`` steps from state ``i`` if the state were known. POMCP
uses ``V[s, depth left]`` at a new leaf instead of a random rollout (``rollout="mdp"``):
it is optimistic about information (QMDP-like) but the tree above the leaf prices what is
unknown. When the reachable set outgrows ``max_states`` (or the transition buffer) the
heuristic switches itself off and the planner falls back to random-legal rollouts.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rospomdp.solvers.tables import (
    M_STATES,
    M_STATUS,
    LegalCache,
    MDPTable,
    mdp_extend,
    mdp_q_py,
    mdp_table,
    state_index_py,
)


class MDPHeuristic:
    """The ``tables.MDPTable`` of one model and planner (see the module docstring)."""

    def __init__(
        self, state_size: int, horizon: int, max_states: int, samples: int, max_transitions: int
    ):
        self.samples = samples
        self.table: MDPTable = mdp_table(state_size, horizon, max_states, max_transitions)
        self._gamma = 1.0

    @property
    def ok(self) -> bool:
        return int(self.table.mc[M_STATUS]) == 0

    @property
    def n_states(self) -> int:
        return int(self.table.mc[M_STATES])

    @property
    def vtab(self) -> np.ndarray:
        return self.table.vtab

    def extend(
        self, compiled: Any, roots: np.ndarray, gamma: float, seed: int, lc: LegalCache
    ) -> int:
        """Enumerate from ``roots`` (filling the planner's legal-action cache ``lc``); -1 =
        overflow."""
        self._gamma = float(gamma)
        return int(mdp_extend(
            compiled.step, compiled.legal, roots, int(compiled.n_actions), self.samples,
            float(gamma), int(seed) & 0x7FFFFFFFFFFFFFFF, lc, self.table,
        ))  # fmt: skip

    def index(self, state: np.ndarray) -> int:
        """The table row of ``state``, or -1."""
        return int(state_index_py(np.ascontiguousarray(state, dtype=np.int64), self.table))

    def q(self, state: np.ndarray, action: int, depth_left: int) -> float | None:
        """Q(state, action) with ``depth_left`` steps to go; None outside the table, NaN for an
        action not legal in the state."""
        i = self.index(state)
        if i < 0:
            return None
        return float(mdp_q_py(i, int(action), int(depth_left), self.table, self._gamma))

    def spread(self) -> float:
        """max - min of the full-horizon values over the enumerated states (0 when empty)."""
        n = self.n_states
        if n == 0 or not self.ok:
            return 0.0
        v = self.table.vtab[:n, -1]
        return float(v.max() - v.min())

    def value(self, state: np.ndarray, depth_left: int) -> float | None:
        """V(state, depth_left), or None for a state outside the enumerated set."""
        i = self.index(state)
        if i < 0:
            return None
        vtab = self.table.vtab
        return float(vtab[i, min(depth_left, vtab.shape[1] - 1)])
