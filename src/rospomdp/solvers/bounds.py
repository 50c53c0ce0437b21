"""Value bounds derived from the model alone (no domain code), for any planner.

* **upper**: the fully observable MDP value ``V(s, steps left)`` of the states reachable from
  the belief (``MDPHeuristic``: enumeration with the model's own ``step``, then value
  iteration) while the reachable set fits ``mdp_max_states``; otherwise, or for a state outside
  the table, ``max(Rmax, 0) (1 - gamma^left) / (1 - gamma)`` with ``Rmax`` the largest
  one-step reward seen (in the table's transitions, else in probe steps of every legal action
  from the belief's particles: an estimate, not a proof, for rewards never sampled).
* **lower**: the value of policies that do not know the hidden state, computed on the
  planner's own scenarios by its kernel (``despot_kernel``): the table's best action for the
  first running scenario played in all of them, random-legal rollouts, or the better.

The prices of invalid actions come from the model (``CompiledModel.invalid_penalty``).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from rospomdp.compile.rng import seed_stream
from rospomdp.solvers.mdp_heuristic import MDPHeuristic
from rospomdp.solvers.tables import M_TRANS, NO_TABLE, LegalCache, MDPTable

log = logging.getLogger(__name__)

#: particles (and draws per legal action) probed for Rmax when there is no table
RMAX_PROBES = 64


def auto_legal_tries(compiled: Any, n_states: int = 8, n_probe: int = 64) -> int:
    """Rejection tries worth making before a random-legal draw enumerates the legal set:
    expected cost 1/f legal calls for legal fraction f, against one state hash for the cached
    enumeration (0 when few actions are legal, as ARMadillo's 5 of 307; up to 4)."""
    rng = seed_stream(0x1E6A1)
    s = np.empty(compiled.state_size, np.int64)
    gen = np.random.default_rng(0x1E6A1)
    n_actions = int(compiled.n_actions)
    hits = total = 0
    for _ in range(n_states):
        compiled.init(s, rng)
        acts = gen.integers(0, n_actions, min(n_probe, n_actions))
        hits += sum(bool(compiled.legal(s, int(a))) for a in acts)
        total += len(acts)
    frac = hits / max(total, 1)
    return 0 if frac < 0.25 else 2 if frac < 0.75 else 4


class ModelBounds:
    """The bound ingredients of one model: its MDP table (when it fits), ``Rmax`` and the
    invalid-action penalty, refreshed from each belief's particles (``prepare``)."""

    def __init__(self, compiled: Any, depth: int, max_states: int, samples: int, seed: int):
        self.compiled = compiled
        self.seed = int(seed)
        self.mdp: MDPHeuristic | None = MDPHeuristic(
            int(compiled.state_size), depth, max_states, samples, max_states * 128
        )
        self.max_states = max_states
        self.rmax = -np.inf
        self.invalid_penalty = float(getattr(compiled, "invalid_penalty", np.nan))

    @property
    def table(self) -> MDPTable:
        """The MDP table, or ``NO_TABLE`` when the reachable states do not fit."""
        return self.mdp.table if self.mdp is not None else NO_TABLE

    def prepare(self, particles: np.ndarray, lc: LegalCache) -> MDPTable:
        """Extend the table to the states reachable from ``particles`` (switching it off for
        good on overflow) and update ``Rmax``; returns the table to search with."""
        c = self.compiled
        if self.mdp is not None:
            if self.mdp.extend(c, particles, float(c.discount), self.seed, lc) < 0:
                log.warning(
                    "bounds: more than %d reachable states; the MDP upper bound is off, "
                    "Rmax x horizon instead",
                    self.max_states,
                )
                self.mdp = None
        tab = self.table
        if tab is not NO_TABLE:
            nt = int(tab.mc[M_TRANS])
            if nt:
                self.rmax = max(self.rmax, float(tab.tr[:nt].max()))
                if np.isnan(self.invalid_penalty):
                    self.invalid_penalty = float(tab.tr[:nt].min())
        else:
            self._probe_rmax(particles)
        if np.isnan(self.invalid_penalty):
            self.invalid_penalty = self.rmax if np.isfinite(self.rmax) else 0.0
        return tab

    def _probe_rmax(self, particles: np.ndarray) -> None:
        c = self.compiled
        rng = seed_stream(self.seed, 0x8A7)
        out = np.empty(c.state_size, np.int64)
        pick = np.linspace(0, len(particles) - 1, min(len(particles), RMAX_PROBES)).astype(int)
        for i in pick:
            s = np.ascontiguousarray(particles[i])
            for a in range(int(c.n_actions)):
                if c.legal(s, a):
                    _o, r, _d = c.step(s, a, out, rng)
                    self.rmax = max(self.rmax, float(r))
