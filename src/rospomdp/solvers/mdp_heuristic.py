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

from rospomdp.solvers.pomcp_kernel import (
    M_STATES,
    M_STATUS,
    N_MC,
    mdp_extend,
    state_index,
)
from rospomdp.solvers.pomcp_kernel import mdp_q_py as mdp_q


class MDPHeuristic:
    """The tables of ``mdp_extend`` for one model and planner (see the module docstring)."""

    def __init__(
        self, state_size: int, horizon: int, max_states: int, samples: int, max_transitions: int
    ):
        cap = 1 << max(4, int(2 * max_states - 1).bit_length())
        self.samples = samples
        self.states = np.empty((max_states, state_size), np.int64)
        self.skey = np.zeros(cap, np.int64)
        self.sidx = np.full(cap, -1, np.int64)
        self.st_off = np.zeros(max_states, np.int64)
        self.st_nt = np.zeros(max_states, np.int64)
        self.ta = np.empty(max_transitions, np.int64)
        self.tn = np.empty(max_transitions, np.int64)
        self.tr = np.empty(max_transitions, np.float64)
        self.tw = np.empty(max_transitions, np.float64)
        self.vtab = np.zeros((max_states, horizon + 1), np.float64)
        self.mc = np.zeros(N_MC, np.int64)
        self._gamma = 1.0

    @property
    def ok(self) -> bool:
        return int(self.mc[M_STATUS]) == 0

    @property
    def n_states(self) -> int:
        return int(self.mc[M_STATES])

    def extend(self, compiled: Any, roots: np.ndarray, gamma: float, seed: int, tree: Any) -> int:
        """Enumerate from ``roots`` (shares the tree's legal-action cache); -1 = overflow."""
        t = tree
        self._gamma = float(gamma)
        return int(mdp_extend(
            compiled.step, compiled.legal, roots, int(compiled.n_actions), self.samples,
            float(gamma), int(seed) & 0x7FFFFFFFFFFFFFFF, t.lkey, t.lidx, t.lmask, t.loff, t.lpool, t.cnt,
            self.states, self.skey, self.sidx, self.st_off, self.st_nt, self.ta, self.tn, self.tr,
            self.tw, self.vtab, self.mc,
        ))  # fmt: skip

    def kernel_tables(self) -> tuple[np.ndarray, ...]:
        """The arrays ``pomcp_kernel.search`` reads (leaf values and Q priors), in its order."""
        return (self.skey, self.sidx, self.vtab, self.st_off, self.st_nt, self.ta, self.tn,
                self.tr, self.tw)  # fmt: skip

    def q(self, state: np.ndarray, action: int, depth_left: int) -> float | None:
        """Q(state, action) with ``depth_left`` steps to go; None outside the table, NaN for an
        action not legal in the state."""
        i = int(state_index(np.ascontiguousarray(state, dtype=np.int64), self.skey, self.sidx))
        if i < 0:
            return None
        return float(mdp_q(i, int(action), int(depth_left), self.st_off, self.st_nt, self.ta,
                           self.tn, self.tr, self.tw, self.vtab, self._gamma))  # fmt: skip

    def spread(self) -> float:
        """max - min of the full-horizon values over the enumerated states (0 when empty)."""
        n = self.n_states
        if n == 0 or not self.ok:
            return 0.0
        v = self.vtab[:n, -1]
        return float(v.max() - v.min())

    def value(self, state: np.ndarray, depth_left: int) -> float | None:
        """V(state, depth_left), or None for a state outside the enumerated set."""
        i = int(state_index(np.ascontiguousarray(state, dtype=np.int64), self.skey, self.sidx))
        if i < 0:
            return None
        return float(self.vtab[i, min(depth_left, self.vtab.shape[1] - 1)])
