"""Value bounds derived from the model alone (no domain code), for any planner.

* **upper**: the fully observable MDP value ``V(s, steps left)`` of the states reachable from
  the belief (``MDPHeuristic``: enumeration with the model's own ``step``, then value
  iteration) while the reachable set fits ``mdp_max_states``. Where it does not, the
  additive abstraction of ``abstraction.py`` (value iteration on projections of the state,
  summed over a decomposition of the reward, the smallest over decompositions: admissible,
  proof there), and ``max(Rmax, 0) (1 - gamma^left) / (1 - gamma)`` with ``Rmax`` the
  one-step reward bound derived from the reward expression's terms (``abstraction``), the
  smaller of the two. With the table on, a state outside it (an outcome the table's draws
  missed) gets the Rmax bound with ``Rmax`` the largest reward in the table's transitions;
  a model without expressions (hand-compiled) gets the largest reward seen in probe steps,
  an estimate.
* **lower**: the value of policies that do not know the hidden state, computed on the
  planner's own scenarios by its kernel (``despot_kernel``): the table's best action for the
  first running scenario played in all of them, random-legal rollouts, or the better.

The prices of invalid actions come from the model (``CompiledModel.invalid_penalty``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from rospomdp.compile.rng import seed_stream
from rospomdp.solvers import abstraction
from rospomdp.solvers.mdp_heuristic import MDPHeuristic
from rospomdp.solvers.tables import (
    M_TRANS,
    NO_ABSTRACTION,
    NO_TABLE,
    AbstractTable,
    LegalCache,
    MDPTable,
)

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
    """The bound ingredients of one model: its MDP table (when it fits), else its additive
    abstraction (built once, on the first belief the table does not fit; ``build_seconds`` is
    what that took, the planner does not charge it to the move), ``Rmax`` and the
    invalid-action penalty, refreshed from each belief's particles (``prepare``)."""

    def __init__(
        self,
        compiled: Any,
        depth: int,
        max_states: int,
        samples: int,
        seed: int,
        abstraction_states: int = 0,
    ):
        self.compiled = compiled
        self.seed = int(seed)
        self.depth = int(depth)
        self.samples = int(samples)
        self.mdp: MDPHeuristic | None = MDPHeuristic(
            int(compiled.state_size), depth, max_states, samples, max_states * 128
        )
        self.max_states = max_states
        self.abstraction_states = int(abstraction_states)
        self.abstraction: abstraction.Abstraction | None = None
        self.build_seconds = 0.0
        #: the clock ``build_seconds`` is measured with (the planner's budget clock)
        self.clock: Callable[[], float] = time.perf_counter
        self.rmax = -np.inf
        self.rmax_proven = False
        self.invalid_penalty = float(getattr(compiled, "invalid_penalty", np.nan))

    @property
    def abstract(self) -> AbstractTable:
        """The additive abstraction, or ``NO_ABSTRACTION`` (with the table on, or none)."""
        if self.mdp is not None or self.abstraction is None:
            return NO_ABSTRACTION
        return self.abstraction.table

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
            self.build_seconds = 0.0
            if self.abstraction is None:
                self._build_abstraction(particles[0])
            if not self.rmax_proven:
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

    def _build_abstraction(self, template: np.ndarray) -> None:
        t0 = self.clock()
        ab = abstraction.build(
            self.compiled, template, self.depth, max(self.abstraction_states, 1),
            self.samples, self.seed,
        )  # fmt: skip
        if self.abstraction_states <= 0:
            ab = abstraction.Abstraction(NO_ABSTRACTION, ab.rmax, [], "off")
        self.abstraction = ab
        if ab.rmax is not None:
            self.rmax = ab.rmax
            self.rmax_proven = True
        if ab.table is NO_ABSTRACTION:
            log.info("bounds: no abstraction upper bound (%s)", ab.reason)
        else:
            log.info("bounds: abstraction upper bound, component sizes %s", ab.sizes)
        self.build_seconds = self.clock() - t0
