"""The risk bound on executed actions (``SolverConfig.max_invalid_risk``), shared by every
planner.

An action is *invalid* in a state where the model's ``legal`` says no (the PLP's
preconditions fail; the world then pays the invalid penalty). Its believed invalid
probability is the share of the belief's (equally weighted) particles in which it is not
legal. With a bound ``eps`` the root choice only takes actions whose probability is at most
``eps``; when none of them qualifies it takes the least risky action and says so (a
*fallback*: ``RootRisk.fallback``, a warning here, an event in the episode log). The search
itself is untouched: only the choice among the root's valued actions changes, so without a
bound (``None``) or with ``eps = 1`` the planner decides exactly as it would without this
module.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from numba import types

from rospomdp.compile.api import LEGAL_FT
from rospomdp.solvers.kernel_cache import kernel
from rospomdp.solvers.tables import F64_1D, I64_1D, I64_2D

log = logging.getLogger(__name__)


@kernel(types.void(LEGAL_FT, I64_2D, I64_1D, F64_1D))
def _invalid_share(legal, particles, actions, out):  # pragma: no cover - compiled
    """``out[j]``: the share of ``particles`` in which ``actions[j]`` is not legal."""
    n = particles.shape[0]
    for j in range(actions.shape[0]):
        bad = 0
        for i in range(n):
            if not legal(particles[i], actions[j]):
                bad += 1
        out[j] = bad / n


def invalid_probability(
    compiled: Any, particles: np.ndarray, actions: np.ndarray | None = None
) -> np.ndarray:
    """The believed invalid probability of each of ``actions`` (default: every ground
    action) under the equally weighted ``particles`` (int64 [n, state_size], n >= 1)."""
    if actions is None:
        actions = np.arange(int(compiled.n_actions), dtype=np.int64)
    acts = np.ascontiguousarray(actions, dtype=np.int64)
    out = np.empty(acts.shape[0], np.float64)
    _invalid_share(compiled.legal, np.ascontiguousarray(particles, dtype=np.int64), acts, out)
    return out


class RootRisk:
    """One decision's risk bound: the belief's invalid probabilities and the bounded choice.

    Built from the belief's own particles (not a planner's topped-up search sample) before
    the search; ``choose`` picks among the root's values, ``of`` gives the executed action's
    believed invalid probability for the plan info. Without a bound only the executed
    action's probability is computed (one ``legal`` call per particle)."""

    def __init__(self, compiled: Any, particles: np.ndarray, eps: float | None):
        self.compiled = compiled
        self.particles = particles
        self.eps = eps
        self.risk = None if eps is None else invalid_probability(compiled, particles)
        self.fallback = False

    def choose(self, values: np.ndarray, planner: str) -> int:
        """The action of highest value (``-inf``: not valued) whose invalid probability is at
        most the bound; without one, the least risky action (ties: the higher value) as a
        fallback, logged."""
        self.fallback = False
        if self.risk is None or self.eps is None:
            return int(np.argmax(values))
        ok = self.risk <= self.eps
        if (ok & np.isfinite(values)).any():
            return int(np.argmax(np.where(ok, values, -np.inf)))
        least = self.risk == self.risk.min()
        action = int(np.argmax(np.where(least, np.nan_to_num(values, nan=-np.inf), -np.inf)))
        if not least[action]:  # no valued action among the least risky: the first of them
            action = int(np.argmax(least))
        self.fallback = True
        log.warning(
            "%s: no valued action has invalid probability <= %g; taking the least risky, %s (%.3g)",
            planner,
            self.eps,
            self.compiled.action_names[action],
            self.risk[action],
        )
        return action

    def of(self, action: int) -> float:
        """The believed invalid probability of ``action``."""
        if self.risk is not None:
            return float(self.risk[action])
        return float(invalid_probability(self.compiled, self.particles, np.array([action]))[0])
