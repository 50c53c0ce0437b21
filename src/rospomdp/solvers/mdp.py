"""A fully observable value estimate derived from the model itself (no domain knowledge).

``MDPValue.build`` explores the states reachable from the initial belief with the compiled
``step`` (every legal action, its outcome distribution estimated from repeated samples), then
runs value iteration on that MDP:

    V(s) = max_a  sum_s' P(s' | s, a) [ r(s, a, s') + gamma * (1 - done) V(s') ]

``V`` is what an agent that could *see* the hidden state would get, so it upper-bounds (up to
sampling error) the value of every belief concentrated on ``s`` — the QMDP bound. POMCP uses it
as the value of a new leaf instead of a random rollout: the search tree above the leaf still
prices information exactly (sensing before picking), while the leaf knows where the goal is.
Illegal actions never appear in ``V`` (a seeing agent does not try them). When the reachable
space is larger than ``max_states`` the estimate is not built and the planner falls back to
rollouts.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from numba import njit, types

from rospomdp.compile.api import LEGAL_FT, RNG, STEP_FT

log = logging.getLogger(__name__)

I64_1D = types.Array(types.int64, 1, "C")
I64_2D = types.Array(types.int64, 2, "C")
F64_1D = types.Array(types.float64, 1, "C")


@njit(inline="always")
def hash_row(s):  # pragma: no cover - compiled
    """64-bit FNV-style hash of a state row (never -1, which marks an empty slot)."""
    h = np.int64(1469598103934665603)
    for i in range(s.shape[0]):
        h = (h ^ s[i]) * np.int64(1099511628211)
    h ^= h >> np.int64(29)
    h *= np.int64(0x3C79AC492BA7B653)
    h ^= h >> np.int64(32)
    if h == -1:
        h = 0
    return h


@njit
def _find(keys, idx, states, s, h):  # pragma: no cover - compiled
    """Index of state ``s`` (hash ``h``) in the table, or -(slot + 1) where it would go."""
    mask = keys.shape[0] - 1
    i = h & mask
    while True:
        if keys[i] == -1:
            return -(i + 1)
        if keys[i] == h:
            j = idx[i]
            same = True
            for k in range(s.shape[0]):
                if states[j, k] != s[k]:
                    same = False
                    break
            if same:
                return j
        i = (i + 1) & mask


@njit
def lookup(keys, idx, states, s):  # pragma: no cover - compiled
    """Index of ``s`` among the explored states, or -1."""
    j = _find(keys, idx, states, s, hash_row(s))
    return j if j >= 0 else -1


EXPLORE_SIG = types.Tuple((I64_2D, I64_1D, I64_1D, I64_2D, F64_1D, types.int64))(
    STEP_FT, LEGAL_FT, I64_2D, types.int64, types.int64, types.int64, types.int64, RNG
)


@njit(EXPLORE_SIG, cache=True)
def explore(step, legal, roots, n_act, max_states, k_min, k_max, rng):  # pragma: no cover
    """Breadth-first exploration from ``roots``. Returns (states, hash keys, hash slots' state
    index, edges [E, 4] = (state, action, next state or -1 if terminal, count), edge reward sums,
    number of states — or -1 if ``max_states`` was exceeded)."""
    size = roots.shape[1]
    cap = 1024
    while cap < 2 * max_states:
        cap *= 2
    keys = np.full(cap, -1, np.int64)
    idx = np.full(cap, -1, np.int64)
    n_alloc = min(max_states, 4096)
    states = np.empty((n_alloc, size), np.int64)
    n = 0
    for r in range(roots.shape[0]):
        s = roots[r]
        h = hash_row(s)
        j = _find(keys, idx, states, s, h)
        if j < 0:
            keys[-j - 1] = h
            idx[-j - 1] = n
            states[n] = s
            n += 1
    e_alloc = 4096
    edges = np.empty((e_alloc, 4), np.int64)
    ersum = np.empty(e_alloc, np.float64)
    ne = 0
    s = np.empty(size, np.int64)
    s2 = np.empty(size, np.int64)
    succ = np.empty((k_max, size), np.int64)
    sdone = np.empty(k_max, np.bool_)
    scount = np.empty(k_max, np.int64)
    srew = np.empty(k_max, np.float64)
    head = 0
    while head < n:
        for k in range(size):
            s[k] = states[head, k]
        for a in range(n_act):
            if not legal(s, a):
                continue
            m = 0
            k = 0
            while k < k_max:
                obs, r, done = step(s, a, s2, rng)
                k += 1
                found = -1
                for q in range(m):
                    if sdone[q] == done:
                        same = True
                        for t in range(size):
                            if succ[q, t] != s2[t]:
                                same = False
                                break
                        if same:
                            found = q
                            break
                if found < 0:
                    for t in range(size):
                        succ[m, t] = s2[t]
                    sdone[m] = done
                    scount[m] = 1
                    srew[m] = r
                    m += 1
                else:
                    scount[found] += 1
                    srew[found] += r
                if k == k_min and m == 1:
                    break  # looks deterministic
            for q in range(m):
                nxt = -1
                if not sdone[q]:
                    h = hash_row(succ[q])
                    j = _find(keys, idx, states, succ[q], h)
                    if j < 0:
                        if n >= max_states:
                            return states[:n], keys, idx, edges[:ne], ersum[:ne], -1
                        if n >= states.shape[0]:
                            bigger = np.empty(
                                (min(2 * states.shape[0], max_states), size), np.int64
                            )
                            bigger[:n] = states[:n]
                            states = bigger
                        keys[-j - 1] = h
                        idx[-j - 1] = n
                        states[n] = succ[q]
                        j = n
                        n += 1
                    nxt = j
                if ne >= edges.shape[0]:
                    e2 = np.empty((2 * edges.shape[0], 4), np.int64)
                    e2[:ne] = edges[:ne]
                    edges = e2
                    r2 = np.empty(2 * ersum.shape[0], np.float64)
                    r2[:ne] = ersum[:ne]
                    ersum = r2
                edges[ne, 0] = head
                edges[ne, 1] = a
                edges[ne, 2] = nxt
                edges[ne, 3] = scount[q]
                ersum[ne] = srew[q]
                ne += 1
        head += 1
    return states[:n], keys, idx, edges[:ne], ersum[:ne], n


@njit(cache=True)
def value_iteration(n, edges, ersum, gamma, tol, max_iter):  # pragma: no cover - compiled
    """Gauss-Seidel value iteration over the explored MDP; returns (V, iterations, residual).
    Edges are grouped by (state, action) in exploration order."""
    v = np.zeros(n, np.float64)
    ne = edges.shape[0]
    # totals per (state, action) group
    tot = np.zeros(ne, np.int64)
    i = 0
    while i < ne:
        j = i
        t = 0
        while j < ne and edges[j, 0] == edges[i, 0] and edges[j, 1] == edges[i, 1]:
            t += edges[j, 3]
            j += 1
        for q in range(i, j):
            tot[q] = t
        i = j
    it = 0
    res = np.inf
    while it < max_iter and res > tol:
        res = 0.0
        i = 0
        while i < ne:
            st = edges[i, 0]
            best = -np.inf
            while i < ne and edges[i, 0] == st:
                a = edges[i, 1]
                q = 0.0
                while i < ne and edges[i, 0] == st and edges[i, 1] == a:
                    nxt = edges[i, 2]
                    val = ersum[i] / edges[i, 3]
                    if nxt >= 0:
                        val += gamma * v[nxt]
                    q += val * edges[i, 3] / tot[i]
                    i += 1
                if q > best:
                    best = q
            d = abs(best - v[st])
            if d > res:
                res = d
            v[st] = best
        it += 1
    return v, it, res


@dataclass
class MDPValue:
    """V(s) for the explored states, with the hash table to find a state's row."""

    states: np.ndarray
    keys: np.ndarray
    idx: np.ndarray
    values: np.ndarray
    iterations: int
    residual: float
    build_seconds: float

    @property
    def n_states(self) -> int:
        return int(self.states.shape[0])

    def value(self, s: np.ndarray) -> float:
        j = lookup(self.keys, self.idx, self.states, np.ascontiguousarray(s, dtype=np.int64))
        return float(self.values[j]) if j >= 0 else float("nan")

    @classmethod
    def build(
        cls,
        compiled,
        roots: np.ndarray,
        rng: np.ndarray,
        max_states: int = 200_000,
        k_min: int = 16,
        k_max: int = 64,
        tol: float = 1e-4,
        max_iter: int = 2000,
    ) -> MDPValue | None:
        """Explore from the distinct rows of ``roots``; None if more than ``max_states``."""
        t0 = time.perf_counter()
        roots = np.ascontiguousarray(np.unique(roots, axis=0), dtype=np.int64)
        states, keys, idx, edges, ersum, n = explore(
            compiled.step,
            compiled.legal,
            roots,
            int(compiled.n_actions),
            int(max_states),
            int(k_min),
            int(k_max),
            rng,
        )
        if n < 0:
            log.info("mdp value: more than %d reachable states; not built", max_states)
            return None
        v, it, res = value_iteration(
            int(n), edges, ersum, float(compiled.discount), tol, int(max_iter)
        )
        dt = time.perf_counter() - t0
        log.info(
            "mdp value: %d states, %d edges, %d iterations (residual %.2g), %.2f s",
            n,
            edges.shape[0],
            it,
            res,
            dt,
        )
        return cls(states, keys, idx, v, int(it), float(res), dt)
