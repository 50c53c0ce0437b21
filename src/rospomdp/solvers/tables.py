"""Compiled tables every planner shares: state hashing, the legal-action cache, the MDP table.

* ``LegalCache``: per-state legal-action sets (``key``/``idx`` hash -> entry; ``mask`` bitset
  and ``off`` (offset, count) into ``pool``, the list of legal actions; ``used`` = (entries,
  pool slots) in use). States are keyed by a 64-bit hash of the row (collision odds
  ~ n^2 / 2^64, ignored). It survives tree resets: a state's legality never changes.
* ``MDPTable``: the fully observable MDP of the states reachable from a belief
  (``mdp_extend``; ``solvers/mdp_heuristic.py`` owns one): ``states`` and their hash index
  (``skey``/``sidx``), transitions ``st_off[i] .. + st_nt[i]`` grouped by action (``ta``
  action, ``tn`` next state or -1 when terminal, ``tr`` reward, ``tw`` weight), values
  ``vtab[i, h]`` with h steps to go, and counters ``mc`` (``M_*`` slots).

Both are named tuples of arrays, passed to the cached kernels as one typed argument each.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types

from rospomdp.compile.api import LEGAL_FT, STEP_FT
from rospomdp.solvers.kernel_cache import kernel

I64_1D = types.Array(types.int64, 1, "C")
I64_2D = types.Array(types.int64, 2, "C")
U64_2D = types.Array(types.uint64, 2, "C")
F64_1D = types.Array(types.float64, 1, "C")
F64_2D = types.Array(types.float64, 2, "C")

_ONE = np.uint64(1)

# LegalCache.used slots
LC_ENTRIES, LC_POOL = 0, 1
# MDPTable.mc slots: states, transitions, status (0 ok, 1 overflow), states already expanded
M_STATES, M_TRANS, M_STATUS, M_DONE = range(4)
N_MC = 4


class LegalCache(NamedTuple):
    key: np.ndarray
    idx: np.ndarray
    mask: np.ndarray
    off: np.ndarray
    pool: np.ndarray
    used: np.ndarray


LEGAL_CACHE_T = types.NamedTuple((I64_1D, I64_1D, U64_2D, I64_2D, I64_1D, I64_1D), LegalCache)


def legal_cache(n_actions: int, entries: int) -> LegalCache:
    """An empty cache of ``entries`` states (a power of two) for a model of ``n_actions``."""
    words = (n_actions + 63) // 64
    return LegalCache(
        np.zeros(2 * entries, np.int64),
        np.full(2 * entries, -1, np.int64),
        np.zeros((entries + 1, words), np.uint64),
        np.zeros((entries + 1, 2), np.int64),
        np.zeros(entries * min(n_actions, 16) + 2 * n_actions, np.int64),
        np.zeros(2, np.int64),
    )


class MDPTable(NamedTuple):
    states: np.ndarray
    skey: np.ndarray
    sidx: np.ndarray
    st_off: np.ndarray
    st_nt: np.ndarray
    ta: np.ndarray
    tn: np.ndarray
    tr: np.ndarray
    tw: np.ndarray
    vtab: np.ndarray
    mc: np.ndarray


MDP_TABLE_T = types.NamedTuple(
    (I64_2D, I64_1D, I64_1D, I64_1D, I64_1D, I64_1D, I64_1D, F64_1D, F64_1D, F64_2D, I64_1D),
    MDPTable,
)


def mdp_table(state_size: int, horizon: int, max_states: int, max_transitions: int) -> MDPTable:
    """An empty table for up to ``max_states`` states, values for 0..``horizon`` steps."""
    cap = 1 << max(4, int(2 * max_states - 1).bit_length())
    return MDPTable(
        np.empty((max_states, state_size), np.int64),
        np.zeros(cap, np.int64),
        np.full(cap, -1, np.int64),
        np.zeros(max_states, np.int64),
        np.zeros(max_states, np.int64),
        np.empty(max_transitions, np.int64),
        np.empty(max_transitions, np.int64),
        np.empty(max_transitions, np.float64),
        np.empty(max_transitions, np.float64),
        np.zeros((max_states, horizon + 1), np.float64),
        np.zeros(N_MC, np.int64),
    )


#: the table of a planner without one (every lookup misses)
NO_TABLE = mdp_table(1, 0, 1, 1)


def _hash_table(n: int) -> np.ndarray:
    """Fixed odd pseudo-random int64 multipliers (SplitMix64 of the slot index)."""
    x = np.arange(1, n + 1, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x ^= x >> np.uint64(31)
    return (x | np.uint64(1)).view(np.int64)


_HASH_N = 4096
_HASH_R = _hash_table(_HASH_N)  # a global array: frozen into the compiled code as a constant


@njit(inline="always")
def hash_state(s):  # pragma: no cover - compiled
    """64-bit hash of a state row: sum of slot * random multiplier (independent products, so
    it pipelines: ~0.3 ns a slot against ~3.5 for a serial FNV chain), then a final mix."""
    h = np.int64(0x2545F4914F6CDD1D)
    n = s.shape[0]
    for i in range(min(n, _HASH_N)):
        h += s[i] * _HASH_R[i]
    for i in range(_HASH_N, n):  # very long states: reuse multipliers, salted by the block
        h += (s[i] ^ (i >> 12)) * _HASH_R[i & (_HASH_N - 1)]
    h ^= h >> np.int64(31)
    h *= np.int64(0x3C79AC492BA7B653)
    h ^= h >> np.int64(29)
    return h


# ---- legal-action cache -------------------------------------------------------------------
@njit(inline="always")
def legal_probe(s, key, idx):  # pragma: no cover - compiled
    """The cache entry of ``s``, or -1."""
    h = hash_state(s)
    m = key.shape[0] - 1
    i = h & m
    while True:
        ent = idx[i]
        if ent == -1:
            return -1
        if key[i] == h:
            return ent
        i = (i + 1) & m


@njit
def legal_miss(legal, s, n_act, lc):  # pragma: no cover - compiled
    """Compute ``s``'s legal set with ``n_act`` legal calls and cache it if there is room.
    When the cache is full the last row is a scratch entry recomputed on every call."""
    key, idx, lmask, loff, lpool, used = lc
    h = hash_state(s)
    cap = key.shape[0]
    i = h & (cap - 1)
    while idx[i] != -1:
        i = (i + 1) & (cap - 1)
    n_ent = used[LC_ENTRIES]
    scratch = lmask.shape[0] - 1
    pool_used = used[LC_POOL]
    full = n_ent >= scratch or 2 * (n_ent + 1) > cap or pool_used + n_act > lpool.shape[0] - n_act
    ent = scratch if full else n_ent
    off = lpool.shape[0] - n_act if full else pool_used
    for w in range(lmask.shape[1]):
        lmask[ent, w] = np.uint64(0)
    k = 0
    for a in range(n_act):
        if legal(s, a):
            lpool[off + k] = a
            k += 1
            lmask[ent, a >> 6] |= _ONE << np.uint64(a & 63)
    loff[ent, 0] = off
    loff[ent, 1] = k
    if not full:
        used[LC_ENTRIES] = n_ent + 1
        used[LC_POOL] = pool_used + k
        key[i] = h
        idx[i] = ent
    return ent


@njit(inline="always")
def legal_entry(legal, s, n_act, lc):  # pragma: no cover - compiled
    """The cache entry of ``s``'s legal set, computed on a miss."""
    ent = legal_probe(s, lc.key, lc.idx)
    if ent < 0:
        ent = legal_miss(legal, s, n_act, lc)
    return ent


# ---- the MDP table --------------------------------------------------------------------------
@njit(inline="always")
def state_index(s, skey, sidx):  # pragma: no cover - compiled
    """Index of ``s`` in an enumerated state table, or -1 (the table is hashed like the
    legal-action cache, so the probe is the same)."""
    return legal_probe(s, skey, sidx)


@njit(inline="always")
def value_at(tab, k, left):  # pragma: no cover - compiled
    """V(state k) with ``left`` steps to go (the longest the table has when left is beyond)."""
    cols = tab.vtab.shape[1]
    return tab.vtab[k, left if left < cols else cols - 1]


@njit(inline="always")
def mdp_q(k, a, left, tab, gamma):  # pragma: no cover - compiled
    """Q(state k, action a) with ``left`` steps to go from the table (NaN: a not legal in k)."""
    base = tab.st_off[k]
    found = False
    acc = 0.0
    vtab = tab.vtab
    col = left - 1 if left - 1 < vtab.shape[1] else vtab.shape[1] - 1
    for i in range(base, base + tab.st_nt[k]):
        if tab.ta[i] == a:
            found = True
            nx = tab.tn[i]
            v = tab.tr[i]
            if nx >= 0 and col > 0:
                v += gamma * vtab[nx, col]
            acc += tab.tw[i] * v
        elif found:
            break
    return acc if found else np.nan


@njit(inline="always")
def q_best(k, col, tab, gamma):  # pragma: no cover - compiled
    """The best action of table state k and its Q, successors valued by ``vtab[:, col]``
    (col 0: the last step, no successor value); action -1 when none is legal. Transitions
    of one action are contiguous: the shared core of value iteration and ``mdp_best``."""
    base = tab.st_off[k]
    ta, tn, tr, tw, vtab = tab.ta, tab.tn, tab.tr, tab.tw, tab.vtab
    best = -np.inf
    ba = -1
    cur = -1
    acc = 0.0
    for i in range(base, base + tab.st_nt[k]):
        if ta[i] != cur:
            if cur >= 0 and acc > best:
                best = acc
                ba = cur
            cur = ta[i]
            acc = 0.0
        nx = tn[i]
        v = tr[i]
        if nx >= 0 and col > 0:
            v += gamma * vtab[nx, col]
        acc += tw[i] * v
    if cur >= 0 and acc > best:
        best = acc
        ba = cur
    return best, ba


@njit(inline="always")
def mdp_best(k, left, tab, gamma):  # pragma: no cover - compiled
    """The table's best action in state k with ``left`` steps to go (-1: none legal)."""
    cols = tab.vtab.shape[1]
    col = left - 1 if left - 1 < cols else cols - 1
    return q_best(k, col, tab, gamma)[1]


@njit
def _insert(s, tab):  # pragma: no cover - compiled
    """Index of ``s``, adding it if new; -1 when the table is full."""
    states, skey, sidx, mc = tab.states, tab.skey, tab.sidx, tab.mc
    h = hash_state(s)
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


EXTEND_SIG = types.int64(
    STEP_FT, LEGAL_FT, I64_2D, types.int64, types.int64, types.float64, types.int64,
    LEGAL_CACHE_T, MDP_TABLE_T,
)  # fmt: skip


@kernel(EXTEND_SIG)
def mdp_extend(step, legal, roots, n_act, samples, gamma, seed, lc, tab):  # pragma: no cover
    """Add ``roots`` and everything reachable from them, then redo value iteration when
    anything was added. Returns the number of states, or -1 once the tables overflowed.

    Each (state, legal action) is drawn ``samples`` times; equal outcomes (next state,
    reward) are merged into one transition of weight count / samples, so a deterministic
    action costs one transition. V[i, 0] = 0; V[i, h] = max over a of sum w (r + gamma
    V[i', h - 1]), terminal successors (i' = -1) worth 0 after their reward; no legal
    action: V = 0."""
    mc = tab.mc
    ta, tn, tr, tw, vtab = tab.ta, tab.tn, tab.tr, tab.tw, tab.vtab
    if mc[M_STATUS] != 0:
        return -1
    size = tab.states.shape[1]
    rng = np.zeros(1, np.uint64)
    s = np.empty(size, np.int64)
    s2 = np.empty(size, np.int64)
    before = mc[M_STATES]
    inv = 1.0 / samples
    for p in range(roots.shape[0]):
        for j in range(size):
            s[j] = roots[p, j]
        if _insert(s, tab) < 0:
            mc[M_STATUS] = 1
            return -1
    i = mc[M_DONE]
    while i < mc[M_STATES]:
        for j in range(size):
            s[j] = tab.states[i, j]
        ent = legal_entry(legal, s, n_act, lc)
        na = lc.off[ent, 1]
        off = lc.off[ent, 0]
        # the state's own stream: its sampled transitions (hence every value) depend on the
        # state alone, not on the order states were found in (resume-safe, deterministic)
        rng[0] = np.uint64(hash_state(s) ^ seed)
        t = mc[M_TRANS]
        if t + na * samples > tn.shape[0]:
            mc[M_STATUS] = 1
            return -1
        tab.st_off[i] = t
        for jj in range(na):
            a = lc.pool[off + jj]  # read before stepping: a miss may rewrite the scratch row
            first = t
            for _ in range(samples):
                _obs, r, done = step(s, a, s2, rng)
                nxt = -1
                if not done:
                    nxt = _insert(s2, tab)
                    if nxt < 0:
                        mc[M_STATUS] = 1
                        return -1
                k = first
                while k < t and not (tn[k] == nxt and tr[k] == r):
                    k += 1
                if k < t:
                    tw[k] += inv
                else:
                    ta[t] = a
                    tn[t] = nxt
                    tr[t] = r
                    tw[t] = inv
                    t += 1
        tab.st_nt[i] = t - tab.st_off[i]
        mc[M_TRANS] = t
        i += 1
        mc[M_DONE] = i
    n = mc[M_STATES]
    if n == before:
        return n
    horizon = vtab.shape[1] - 1
    for k in range(n):
        vtab[k, 0] = 0.0
    for h in range(1, horizon + 1):
        for k in range(n):
            best, ba = q_best(k, h - 1, tab, gamma)
            vtab[k, h] = best if ba >= 0 else 0.0
    return n


@kernel(types.int64(I64_1D, MDP_TABLE_T))
def state_index_py(s, tab):  # pragma: no cover - compiled
    """``state_index`` for the Python side."""
    return state_index(s, tab.skey, tab.sidx)


@kernel(types.float64(types.int64, types.int64, types.int64, MDP_TABLE_T, types.float64))
def mdp_q_py(k, a, left, tab, gamma):  # pragma: no cover - compiled
    """``mdp_q`` for the Python side (tests, ``MDPHeuristic.q``)."""
    return mdp_q(k, a, left, tab, gamma)


# ---- additive abstractions (``solvers/abstraction.py`` builds them) ------------------------
class AbstractTable(NamedTuple):
    """Values of abstract MDPs over projections of the state (``abstraction.py``): component
    ``c`` reads state slots ``slots[c, :np[c]]``; its abstract state index is
    ``sum (s[slot] - low) * mult``, its values ``vtab[row0[c] + index, h]`` (h steps to go);
    ``dec[c]`` is the decomposition it belongs to; ``mc`` = (components, decompositions)."""

    slots: np.ndarray
    low: np.ndarray
    mult: np.ndarray
    npat: np.ndarray
    row0: np.ndarray
    dec: np.ndarray
    vtab: np.ndarray
    mc: np.ndarray


ABSTRACT_TABLE_T = types.NamedTuple(
    (I64_2D, I64_2D, I64_2D, I64_1D, I64_1D, I64_1D, F64_2D, I64_1D), AbstractTable
)


def abstract_table(
    slots: list[list[int]],
    low: list[list[int]],
    mult: list[list[int]],
    dec: list[int],
    values: list[np.ndarray],
) -> AbstractTable:
    """Pack components (their slots, lows, multipliers, decomposition ids and value arrays
    ``[n_abstract_states, horizon + 1]``) into one ``AbstractTable``."""
    c = len(slots)
    p = max([len(x) for x in slots] + [1])
    sl = np.zeros((max(c, 1), p), np.int64)
    lo = np.zeros((max(c, 1), p), np.int64)
    mu = np.zeros((max(c, 1), p), np.int64)
    n = np.zeros(max(c, 1), np.int64)
    row0 = np.zeros(max(c, 1), np.int64)
    rows = 0
    for i in range(c):
        n[i] = len(slots[i])
        sl[i, : n[i]] = slots[i]
        lo[i, : n[i]] = low[i]
        mu[i, : n[i]] = mult[i]
        row0[i] = rows
        rows += values[i].shape[0]
    cols = values[0].shape[1] if values else 1
    vt = np.zeros((max(rows, 1), cols), np.float64)
    for i in range(c):
        vt[row0[i] : row0[i] + values[i].shape[0]] = values[i]
    d = np.zeros(max(c, 1), np.int64)
    d[:c] = dec
    return AbstractTable(sl, lo, mu, n, row0, d, vt, np.array([c, max(dec) + 1 if dec else 0]))


#: no abstraction (every lookup gives +inf)
NO_ABSTRACTION = abstract_table([], [], [], [], [])


@njit(inline="always")
def abstract_value(ab, s, left):  # pragma: no cover - compiled
    """The abstraction's upper bound of state ``s`` with ``left`` steps to go: per
    decomposition the sum of its components' values, the smallest over decompositions (each
    sum is an upper bound, so the smallest is too); +inf without an abstraction."""
    n_c, n_d = ab.mc[0], ab.mc[1]
    if n_c == 0:
        return np.inf
    cols = ab.vtab.shape[1]
    col = left if left < cols else cols - 1
    best = np.inf
    for d in range(n_d):
        tot = 0.0
        for c in range(n_c):
            if ab.dec[c] != d:
                continue
            k = ab.row0[c]
            for j in range(ab.npat[c]):
                k += (s[ab.slots[c, j]] - ab.low[c, j]) * ab.mult[c, j]
            tot += ab.vtab[k, col]
        best = min(best, tot)
    return best


ABS_BUILD_SIG = types.int64(
    STEP_FT, I64_1D, I64_1D, I64_1D, I64_1D, types.int64, types.int64, types.int64,
    I64_1D, I64_1D, I64_1D, I64_1D, F64_1D,
)  # fmt: skip


@kernel(ABS_BUILD_SIG)
def abstract_transitions(
    step, template, slots, low, radix, n_act, samples, seed, off, nz_out, flags, cnt, tw
):  # pragma: no cover
    """The sampled transitions of one component's abstract MDP: for every abstract state z
    (mixed radix over ``slots``, the last slot fastest) and action a, the
    state ``template`` with the pattern slots set to z is stepped ``samples`` times; the
    outcomes (next abstract state, done, invalid) are merged with weights count / samples.
    Transitions of (z, a) are ``off[z * n_act + a] .. off[z * n_act + a + 1]`` in ``nz_out``
    (next z), ``flags`` (1 done, 2 invalid) and ``tw``. Returns the transitions written, or
    -1 when the buffers are too small. The pattern is closed under the model's dependencies
    (``abstraction.py``), so the outcome does not depend on the template's other slots."""
    m = slots.shape[0]
    nz = 1
    for j in range(m):
        nz *= radix[j]
    s = template.copy()
    s2 = template.copy()
    rng = np.zeros(1, np.uint64)
    inv = 1.0 / samples
    t = 0
    for z in range(nz):
        rem = z
        for j in range(m - 1, -1, -1):
            s[slots[j]] = low[j] + rem % radix[j]
            rem //= radix[j]
        for a in range(n_act):
            off[z * n_act + a] = t
            first = t
            rng[0] = np.uint64(hash_state(s) ^ seed) + np.uint64(a)
            for _ in range(samples):
                obs, _r, done = step(s, a, s2, rng)
                z2 = 0
                for j in range(m):
                    v = s2[slots[j]] - low[j]
                    if v < 0 or v >= radix[j]:
                        return -2
                    z2 = z2 * radix[j] + v
                f = (1 if done else 0) | (2 if obs == -1 else 0)
                k = first
                while k < t and not (nz_out[k] == z2 and flags[k] == f):
                    k += 1
                if k < t:
                    tw[k] += inv
                else:
                    if t >= nz_out.shape[0]:
                        return -1
                    nz_out[t] = z2
                    flags[t] = f
                    tw[t] = inv
                    t += 1
    off[nz * n_act] = t
    cnt[0] = t
    return t


ABS_VI_SIG = types.void(
    I64_1D, I64_1D, I64_1D, F64_1D, F64_2D, F64_1D, types.float64, types.float64,
    types.int64, F64_2D,
)  # fmt: skip


@kernel(ABS_VI_SIG)
def abstract_values(off, nz_out, flags, tw, rew, goal, penalty, gamma, n_act, vtab):
    """Finite-horizon value iteration of one abstract MDP: ``vtab[z, h]`` = max over a of
    sum over its transitions of w (r + gamma vtab[z', h - 1]) (0 after done), where r is
    ``penalty`` for an invalid outcome and ``rew[z, a] + goal[z']`` otherwise."""
    nz = rew.shape[0]
    for z in range(nz):
        vtab[z, 0] = 0.0
    for h in range(1, vtab.shape[1]):
        for z in range(nz):
            best = -np.inf
            for a in range(n_act):
                acc = 0.0
                for k in range(off[z * n_act + a], off[z * n_act + a + 1]):
                    z2 = nz_out[k]
                    f = flags[k]
                    if f & 2:
                        r = penalty
                    else:
                        r = rew[z, a] + goal[z2]
                    if not f & 1:
                        r += gamma * vtab[z2, h - 1]
                    acc += tw[k] * r
                best = max(best, acc)
            vtab[z, h] = best
