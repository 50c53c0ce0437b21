"""A leaf value derived from the model itself: the fully observable MDP's finite-horizon value.

The states reachable from the belief's particles are enumerated by breadth-first search with
the model's own ``step`` (every legal action, ``samples`` draws each, so stochastic outcomes are
estimated by their empirical frequencies), then value iteration gives ``V[i, h]``, the best
expected discounted return in ``h`` steps from state ``i`` if the state were known. POMCP
uses ``V[s, depth left]`` at a new leaf instead of a random rollout (``rollout="mdp"``):
it is optimistic about information (QMDP-like) but the tree above the leaf prices what is
unknown. When the reachable set outgrows ``max_states`` (or the transition buffer) the
heuristic switches itself off and the planner falls back to random-legal rollouts.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, types

from rospomdp.compile.api import LEGAL_FT, STEP_FT
from rospomdp.solvers.pomcp_kernel import (
    F64_2D,
    I64_1D,
    I64_2D,
    U64_2D,
    _hash_state,
    _legal_miss,
    _legal_probe,
    state_index,
)

# mc[] slots: states, transitions, status (0 ok, 1 overflow), states already expanded
M_STATES, M_TRANS, M_STATUS, M_DONE = range(4)
N_MC = 4

F64_1D = types.Array(types.float64, 1, "C")

EXTEND_SIG = types.int64(
    STEP_FT, LEGAL_FT, I64_2D, types.int64, types.int64, types.float64, types.int64,
    I64_1D, I64_1D, U64_2D, I64_2D, I64_1D, I64_1D,
    I64_2D, I64_1D, I64_1D, I64_1D, I64_1D, I64_1D, F64_1D, F64_2D, I64_1D,
)  # fmt: skip


@njit
def _insert(s, states, skey, sidx, mc):  # pragma: no cover - compiled
    """Index of ``s``, adding it if new; -1 when the table is full."""
    h = _hash_state(s)
    m = skey.shape[0] - 1
    i = h & m
    while True:
        k = sidx[i]
        if k == -1:
            break
        if skey[i] == h:
            return k
        i = (i + 1) & m
    n = mc[M_STATES]
    if n >= states.shape[0] or 2 * (n + 1) > skey.shape[0]:
        return -1
    for j in range(s.shape[0]):
        states[n, j] = s[j]
    skey[i] = h
    sidx[i] = n
    mc[M_STATES] = n + 1
    return n


@njit(EXTEND_SIG, cache=True)
def mdp_extend(
    step,
    legal,
    roots,
    n_act,
    samples,
    gamma,
    seed,
    lkey,
    lidx,
    lmask,
    loff,
    lpool,
    cnt,
    states,
    skey,
    sidx,
    st_off,
    st_na,
    tn,
    tr,
    vtab,
    mc,
):  # pragma: no cover - compiled
    """Add ``roots`` and everything reachable from them, then redo value iteration when
    anything was added. Returns the number of states, or -1 once the tables overflowed.

    V[i, 0] = 0; V[i, h] = max over legal a of mean over samples (r + gamma V[i', h - 1]),
    with terminal successors worth 0 after their reward; no legal action: V = 0."""
    if mc[M_STATUS] != 0:
        return -1
    size = states.shape[1]
    rng = np.zeros(1, np.uint64)
    s = np.empty(size, np.int64)
    s2 = np.empty(size, np.int64)
    before = mc[M_STATES]
    for p in range(roots.shape[0]):
        for j in range(size):
            s[j] = roots[p, j]
        if _insert(s, states, skey, sidx, mc) < 0:
            mc[M_STATUS] = 1
            return -1
    i = mc[M_DONE]
    while i < mc[M_STATES]:
        for j in range(size):
            s[j] = states[i, j]
        ent = _legal_probe(s, lkey, lidx)
        if ent < 0:
            ent = _legal_miss(legal, s, n_act, lkey, lidx, lmask, loff, lpool, cnt)
        na = loff[ent, 1]
        off = loff[ent, 0]
        # the state's own stream: its sampled transitions (hence every value) depend on the
        # state alone, not on the order states were found in (resume-safe, deterministic)
        rng[0] = np.uint64(_hash_state(s) ^ seed)
        t = mc[M_TRANS]
        if t + na * samples > tn.shape[0]:
            mc[M_STATUS] = 1
            return -1
        st_off[i] = t
        st_na[i] = na
        for jj in range(na):
            a = lpool[off + jj]  # read before stepping: a miss may rewrite the scratch row
            for _ in range(samples):
                _obs, r, done = step(s, a, s2, rng)
                nxt = -1
                if not done:
                    nxt = _insert(s2, states, skey, sidx, mc)
                    if nxt < 0:
                        mc[M_STATUS] = 1
                        return -1
                tn[t] = nxt
                tr[t] = r
                t += 1
        mc[M_TRANS] = t
        i += 1
        mc[M_DONE] = i
    n = mc[M_STATES]
    if n == before:
        return n
    horizon = vtab.shape[1] - 1
    inv = 1.0 / samples
    for k in range(n):
        vtab[k, 0] = 0.0
    for h in range(1, horizon + 1):
        for k in range(n):
            na = st_na[k]
            if na == 0:
                vtab[k, h] = 0.0
                continue
            best = -np.inf
            base = st_off[k]
            for jj in range(na):
                acc = 0.0
                for q in range(samples):
                    idx = base + jj * samples + q
                    nx = tn[idx]
                    acc += tr[idx]
                    if nx >= 0:
                        acc += gamma * vtab[nx, h - 1]
                acc *= inv
                if acc > best:
                    best = acc
            vtab[k, h] = best
    return n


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
        self.st_na = np.zeros(max_states, np.int64)
        self.tn = np.empty(max_transitions, np.int64)
        self.tr = np.empty(max_transitions, np.float64)
        self.vtab = np.zeros((max_states, horizon + 1), np.float64)
        self.mc = np.zeros(N_MC, np.int64)

    @property
    def ok(self) -> bool:
        return int(self.mc[M_STATUS]) == 0

    @property
    def n_states(self) -> int:
        return int(self.mc[M_STATES])

    def extend(self, compiled: Any, roots: np.ndarray, gamma: float, seed: int, tree: Any) -> int:
        """Enumerate from ``roots`` (shares the tree's legal-action cache); -1 = overflow."""
        t = tree
        return int(mdp_extend(
            compiled.step, compiled.legal, roots, int(compiled.n_actions), self.samples,
            float(gamma), int(seed) & 0x7FFFFFFFFFFFFFFF, t.lkey, t.lidx, t.lmask, t.loff, t.lpool, t.cnt,
            self.states, self.skey, self.sidx, self.st_off, self.st_na, self.tn, self.tr,
            self.vtab, self.mc,
        ))  # fmt: skip

    def value(self, state: np.ndarray, depth_left: int) -> float | None:
        """V(state, depth_left), or None for a state outside the enumerated set."""
        i = int(state_index(np.ascontiguousarray(state, dtype=np.int64), self.skey, self.sidx))
        if i < 0:
            return None
        return float(self.vtab[i, min(depth_left, self.vtab.shape[1] - 1)])
