"""The POMCP search kernel: one cached numba function shared by every compiled model.

The model's ``step``/``legal`` arrive as first-class functions (``types.FunctionType``,
shared/notes/numba.md pattern B), so the kernel compiles once and loads from the disk cache in
milliseconds for any model. The tree is flat arrays (see ``Tree``):

* nodes ``nd[M, 4]`` = (visits, first edge, parent edge, states averaged into the node's
  priors) and ``nmask[M, W]``, the bitset of the node's candidate actions (one edge per
  candidate);
* edges ``ed[E, 5]`` = (node, action, next edge of the node, visits, states averaged into the
  edge's prior), ``eq[E]`` the mean return of taking the action at the node (virtual prior
  visits included) and ``pq[E]`` the edge's prior value (a linked list per node: a node's
  candidate set grows as new states reach it);
* children ``ht[H, 3]`` = (edge, obs, child): open addressing, linear probing, load <= 1/2;
* a per-state cache of legal-action sets (``lkey``/``lidx`` hash -> entry; ``lmask`` bitset,
  ``loff`` (offset, count) into ``lpool``, the list of legal actions). States are keyed by a
  64-bit hash of the row (collision odds ~ n^2 / 2^64, ignored).

All counters live in ``cnt`` and all randomness in the caller's SplitMix64 stream, so N
simulations give the same tree whether run in one call or in many batches.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

from rospomdp.compile.api import LEGAL_FT, RNG, STEP_FT
from rospomdp.compile.rng import randint

KERNEL_VERSION = "pomcp-5"  # bump when the arrays' meaning changes

I64_1D = types.Array(types.int64, 1, "C")
I64_2D = types.Array(types.int64, 2, "C")
U64_2D = types.Array(types.uint64, 2, "C")
F64_1D = types.Array(types.float64, 1, "C")
F64_2D = types.Array(types.float64, 2, "C")

# cnt[] slots
C_NODES, C_EDGES, C_ROOT, C_HT, C_SIMS, C_DEPTH, C_LCE, C_LCP, C_FULL = range(9)
N_CNT = 9
# fp[] slots: absolute c (<0: auto), scale of auto c, discount, min / max one-step reward seen,
# count / mean / sum of squared deviations of the simulations' root returns (Welford)
# and the spread of the mdp table's values (F_VSPREAD, 0 = unknown)
F_C, F_CSCALE, F_GAMMA, F_RMIN, F_RMAX, F_GN, F_GMEAN, F_GM2, F_VSPREAD = range(9)
N_FP = 9
# ip[] slots
# I_LEAF: 1 = value new leaves by the MDP table (``mdp_heuristic``) when the state is in it;
# 2 = the table is on for the priors only (leaves by rollouts); 3 = leaves by the table's
# policy for another particle (``_blind_leaf``); 0 = no table
# I_CMODE: auto ucb c from 0 = the one-step reward spread, 1 = the root returns' std deviation,
# 2 = the spread of the mdp values (``F_VSPREAD``; the reward spread while it is unknown)
# I_PRIOR: virtual visits a new edge starts with at the MDP table's Q value (0 = off)
# I_NOOP: rollout redraws of an action that left the state unchanged at no gain (0 = off)
# I_PSTATES: simulated states whose Q values a node's priors average (1 = the creating state)
(I_MAXDEPTH, I_ROLLOUT, I_NACT, I_TRIES, I_CAND, I_MERGE, I_LEAF, I_CMODE, I_PRIOR, I_NOOP,
 I_PSTATES) = range(11)  # fmt: skip
N_IP = 11
#: simulations whose returns must be seen before the return-based c replaces the reward one
MIN_RETURNS = 32
#: root particles probed per action for the one-step priors when there is no MDP table
PRIOR_PROBES = 256
#: slots of the per-rollout set of visited states (power of two; rollouts longer than half
#: of it stop recording, so later revisits are not redrawn)
ROLLOUT_SEEN = 512

_ONE = np.uint64(1)
_NEG_INF = -np.inf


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
def _hash_state(s):  # pragma: no cover - compiled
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


@njit(inline="always")
def _ht_slot(e, obs, mask):  # pragma: no cover - compiled
    h = e * np.int64(0x1E3779B97F4A7C15) + obs * np.int64(0x632BE59BD9B4E019)
    h ^= h >> np.int64(31)
    h *= np.int64(0x3C79AC492BA7B653)
    h ^= h >> np.int64(29)
    return h & mask


@njit(inline="always")
def ht_find(ht, e, obs):  # pragma: no cover - compiled
    """The child under (edge, obs), or -1."""
    mask = ht.shape[0] - 1
    i = _ht_slot(e, obs, mask)
    while True:
        k = ht[i, 0]
        if k == -1:
            return -1
        if k == e and ht[i, 1] == obs:
            return ht[i, 2]
        i = (i + 1) & mask


@njit
def _ht_insert(ht, e, obs, child):  # pragma: no cover - compiled
    mask = ht.shape[0] - 1
    i = _ht_slot(e, obs, mask)
    while ht[i, 0] != -1:
        i = (i + 1) & mask
    ht[i, 0] = e
    ht[i, 1] = obs
    ht[i, 2] = child


@njit(inline="always")
def _legal_probe(s, lkey, lidx):  # pragma: no cover - compiled
    """The cache entry of ``s``, or -1."""
    h = _hash_state(s)
    m = lkey.shape[0] - 1
    i = h & m
    while True:
        ent = lidx[i]
        if ent == -1:
            return -1
        if lkey[i] == h:
            return ent
        i = (i + 1) & m


@njit(inline="always")
def state_index(s, skey, sidx):  # pragma: no cover - compiled
    """Index of ``s`` in an enumerated state table (``mdp_heuristic``), or -1."""
    h = _hash_state(s)
    m = skey.shape[0] - 1
    i = h & m
    while True:
        k = sidx[i]
        if k == -1:
            return -1
        if skey[i] == h:
            return k
        i = (i + 1) & m


@njit(inline="always")
def mdp_q(k, a, left, st_off, st_nt, ta, tn, tr, tw, vtab, gamma):  # pragma: no cover
    """Q(state k, action a) with ``left`` steps to go from the table (NaN: a not legal in k)."""
    base = st_off[k]
    found = False
    acc = 0.0
    col = left - 1 if left - 1 < vtab.shape[1] else vtab.shape[1] - 1
    for idx in range(base, base + st_nt[k]):
        if ta[idx] == a:
            found = True
            nx = tn[idx]
            v = tr[idx]
            if nx >= 0 and col > 0:
                v += gamma * vtab[nx, col]
            acc += tw[idx] * v
        elif found:
            break
    return acc if found else np.nan


@njit(inline="always")
def _q_best(k, col, st_off, st_nt, ta, tn, tr, tw, vtab, gamma):  # pragma: no cover
    """The best action of table state k and its Q, successors valued by ``vtab[:, col]``
    (col 0: the last step, no successor value); action -1 when none is legal. Transitions
    of one action are contiguous: the shared core of value iteration and ``mdp_best``."""
    base = st_off[k]
    best = -np.inf
    ba = -1
    cur = -1
    acc = 0.0
    for idx in range(base, base + st_nt[k]):
        if ta[idx] != cur:
            if cur >= 0 and acc > best:
                best = acc
                ba = cur
            cur = ta[idx]
            acc = 0.0
        nx = tn[idx]
        v = tr[idx]
        if nx >= 0 and col > 0:
            v += gamma * vtab[nx, col]
        acc += tw[idx] * v
    if cur >= 0 and acc > best:
        best = acc
        ba = cur
    return best, ba


@njit(inline="always")
def mdp_best(k, left, st_off, st_nt, ta, tn, tr, tw, vtab, gamma):  # pragma: no cover
    """The table's best action in state k with ``left`` steps to go (-1: none legal)."""
    col = left - 1 if left - 1 < vtab.shape[1] else vtab.shape[1] - 1
    return _q_best(k, col, st_off, st_nt, ta, tn, tr, tw, vtab, gamma)[1]


@njit
def _legal_miss(legal, s, n_act, lkey, lidx, lmask, loff, lpool, cnt):  # pragma: no cover
    """Compute ``s``'s legal set with ``n_act`` legal calls and cache it if there is room.
    When the cache is full the last row is a scratch entry recomputed on every call."""
    h = _hash_state(s)
    cap = lkey.shape[0]
    i = h & (cap - 1)
    while lidx[i] != -1:
        i = (i + 1) & (cap - 1)
    n_ent = cnt[C_LCE]
    scratch = lmask.shape[0] - 1
    pool_used = cnt[C_LCP]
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
        cnt[C_LCE] = n_ent + 1
        cnt[C_LCP] = pool_used + k
        lkey[i] = h
        lidx[i] = ent
    return ent


@njit
def _add_edge(node, a, nd, nmask, ed, eq, cnt):  # pragma: no cover - compiled
    e = cnt[C_EDGES]
    if e >= ed.shape[0]:
        cnt[C_FULL] += 1
        return False
    cnt[C_EDGES] = e + 1
    ed[e, 0] = node
    ed[e, 1] = a
    ed[e, 2] = nd[node, 1]
    ed[e, 3] = 0
    ed[e, 4] = 0
    eq[e] = 0.0
    nd[node, 1] = e
    nmask[node, a >> 6] |= _ONE << np.uint64(a & 63)
    return True


@njit
def _merge_add(node, ent, nd, nmask, ed, eq, cnt, loff, lpool):  # pragma: no cover
    """Add an edge for each action of cache entry ``ent`` the node does not have yet."""
    off = loff[ent, 0]
    for j in range(loff[ent, 1]):
        a = lpool[off + j]
        if (nmask[node, a >> 6] >> np.uint64(a & 63)) & _ONE == 0:
            if not _add_edge(node, a, nd, nmask, ed, eq, cnt):
                return


@njit
def _add_all(node, n_act, nd, nmask, ed, eq, cnt):  # pragma: no cover - compiled
    if nd[node, 1] != -1:
        return
    for a in range(n_act - 1, -1, -1):
        if not _add_edge(node, a, nd, nmask, ed, eq, cnt):
            return


@njit(inline="always")
def _eligible(e, ed, only_state, ent, lmask):  # pragma: no cover - compiled
    if not only_state:
        return True
    a = ed[e, 1]
    return (lmask[ent, a >> 6] >> np.uint64(a & 63)) & _ONE == _ONE


@njit(inline="always")
def _select(node, nd, ed, eq, c, rng, only_state, ent, lmask):  # pragma: no cover
    """UCB1: an untried candidate first (uniformly), else argmax Q + c sqrt(ln N / n)."""
    n_unv = 0
    n_cand = 0
    e = nd[node, 1]
    while e != -1:
        if _eligible(e, ed, only_state, ent, lmask):
            n_cand += 1
            if ed[e, 3] == 0:
                n_unv += 1
        e = ed[e, 2]
    if n_cand == 0:
        return -1
    if n_unv > 0:
        k = randint(rng, n_unv)
        e = nd[node, 1]
        while True:
            if ed[e, 3] == 0 and _eligible(e, ed, only_state, ent, lmask):
                if k == 0:
                    return e
                k -= 1
            e = ed[e, 2]
    log_n = np.log(max(nd[node, 0], 1))
    best = _NEG_INF
    be = -1
    e = nd[node, 1]
    while e != -1:
        if _eligible(e, ed, only_state, ent, lmask):
            v = eq[e] + c * np.sqrt(log_n / ed[e, 3])
            if v > best:
                best = v
                be = e
        e = ed[e, 2]
    return be


@njit(inline="always")
def auto_c(fp, mode):  # pragma: no cover - compiled
    """The exploration constant: ``fp[F_C]`` if set, else scale x (std of the root returns
    when mode 1 and enough were seen; the mdp value spread in mode 2 when known; else the
    spread of one-step rewards)."""
    if fp[F_C] >= 0.0:
        return fp[F_C]
    if mode == 2 and fp[F_VSPREAD] > 0.0:
        return fp[F_CSCALE] * fp[F_VSPREAD]
    if mode == 1 and fp[F_GN] >= MIN_RETURNS:
        return fp[F_CSCALE] * np.sqrt(fp[F_GM2] / (fp[F_GN] - 1.0))
    if fp[F_RMAX] >= fp[F_RMIN]:
        return fp[F_CSCALE] * (fp[F_RMAX] - fp[F_RMIN])
    return 0.0


@njit(cache=True)
def current_c(fp, mode):  # pragma: no cover - compiled
    """``auto_c`` for the Python side (``PlanInfo.ucb_c``)."""
    return auto_c(fp, mode)


@njit(inline="always")
def _note_reward(fp, r):  # pragma: no cover - compiled
    """Widen the observed reward range [F_RMIN, F_RMAX] that scales the UCB constant."""
    if r < fp[F_RMIN]:
        fp[F_RMIN] = r
    if r > fp[F_RMAX]:
        fp[F_RMAX] = r


@njit(inline="always")
def _seen_slot(seen, s):  # pragma: no cover - compiled
    """(hash, slot) of state ``s`` in a rollout's visited set ``seen`` (open addressing,
    linear probe; 0 marks an empty slot, hashes are odd): the slot holds ``hash`` if
    the state was seen, else it is the empty slot where it would go."""
    h = _hash_state(s) | 1
    m = seen.shape[0] - 1
    i = h & m
    while seen[i] != 0 and seen[i] != h:
        i = (i + 1) & m
    return h, i


# Hot paths below are written flat, on purpose: any numba function boundary (even an inlined
# one) around code that makes a call costs ~2 atomic refcount updates per array argument,
# which measured 2.5-3x the cost of a cached legal-set lookup. Only call-free helpers are
# inlined; calls (legal-set misses, new edges) sit on cold branches of the caller.
@njit
def _rollout(
    step,
    legal,
    s,
    s2,
    depth,
    max_depth,
    code,
    tries,
    rng,
    n_act,
    gamma,
    lkey,
    lidx,
    lmask,
    loff,
    lpool,
    cnt,
    fp,
    noop,
    seen,
):  # pragma: no cover - compiled
    """Discounted return of the default policy from ``s`` until ``max_depth`` or done; the
    final state is left in ``s2`` when an odd number of steps was taken, else in ``s``.

    ``noop`` > 0: a drawn action that leads back to a state this rollout has already been
    in (the current one included: a check, a move into a wall) with reward <= 0 is redrawn,
    up to ``noop`` times per step: a rollout sees no observations, so walking in a circle
    can only delay and cost. When the redraws run out, the draw of this step with the best
    reward stands (stepped again): a rollout boxed in by states it has seen takes a free
    revisit rather than the last draw's penalty. ``seen`` is the visited set (all zeros on
    entry and on return).

    code 0 "random": uniform over all actions (illegal ones pay the penalty). code 1
    "random-legal": uniform over the actions legal in the simulated state: ``tries``
    rejection draws, then the cached exact enumeration; a mixture of uniforms over the same
    set, so exactly uniform. New policies: add a code here and in ``base.ROLLOUTS``."""
    g = 0.0
    disc = 1.0
    redraws = 0
    best_a = -1  # the best-rewarded redrawn action of this step
    best_r = _NEG_INF
    n_seen = 0
    if noop > 0:  # record the start state
        h = _hash_state(s) | 1
        seen[h & (seen.shape[0] - 1)] = h
        n_seen = 1
    while depth < max_depth:
        a = -1
        if code == 0:
            a = randint(rng, n_act)
        else:
            for _ in range(tries):
                b = randint(rng, n_act)
                if legal(s, b):
                    a = b
                    break
            if a < 0:
                ent = _legal_probe(s, lkey, lidx)
                if ent < 0:
                    ent = _legal_miss(legal, s, n_act, lkey, lidx, lmask, loff, lpool, cnt)
                k = loff[ent, 1]
                if k == 0:
                    break  # nothing legal: the rollout ends here
                a = lpool[loff[ent, 0] + randint(rng, k)]
        obs, r, done = step(s, a, s2, rng)
        _note_reward(fp, r)
        if noop > 0 and not done:
            h, i = _seen_slot(seen, s2)
            if seen[i] == h and r <= 0.0:
                if redraws < noop:
                    redraws += 1
                    if r > best_r:
                        best_r = r
                        best_a = a
                    continue
                if best_r > r:  # out of redraws: the best draw of this step stands
                    a = best_a
                    obs, r, done = step(s, a, s2, rng)
                    _note_reward(fp, r)
                    if not done:
                        h, i = _seen_slot(seen, s2)
            if not done and seen[i] == 0 and 2 * (n_seen + 1) <= seen.shape[0]:
                seen[i] = h
                n_seen += 1
        redraws = 0
        best_a = -1
        best_r = _NEG_INF
        s, s2 = s2, s
        g += disc * r
        disc *= gamma
        depth += 1
        if done:
            break
    if n_seen > 0:
        seen[:] = 0
    return g


@njit  # lazy and uncached: only the tests call it, so users never pay its compile
def rollout_successors(
    step,
    legal,
    s0,
    n_act,
    code,
    tries,
    rng,
    lkey,
    lidx,
    lmask,
    loff,
    lpool,
    cnt,
    out,
    rets,
    noop=0,
):  # pragma: no cover - compiled
    """``out.shape[0]`` one-step rollouts from ``s0``, successor states in ``out`` and rewards
    in ``rets`` (drives the real rollout code, for the policy's statistical tests)."""
    fp = np.zeros(N_FP, np.float64)
    seen = np.zeros(ROLLOUT_SEEN, np.int64)
    s = np.empty(s0.shape[0], np.int64)
    s2 = np.empty(s0.shape[0], np.int64)
    for i in range(out.shape[0]):
        for j in range(s0.shape[0]):
            s[j] = s0[j]
            s2[j] = s0[j]
        rets[i] = _rollout(
            step,
            legal,
            s,
            s2,
            0,
            1,
            code,
            tries,
            rng,
            n_act,
            1.0,
            lkey,
            lidx,
            lmask,
            loff,
            lpool,
            cnt,
            fp,
            noop,
            seen,
        )
        for j in range(s0.shape[0]):
            out[i, j] = s2[j]


SEARCH_SIG = types.int64(
    STEP_FT,
    LEGAL_FT,
    I64_2D,
    types.int64,
    I64_2D,
    U64_2D,
    I64_2D,
    F64_1D,
    F64_1D,
    I64_2D,
    I64_1D,
    I64_1D,
    I64_1D,
    U64_2D,
    I64_2D,
    I64_1D,
    F64_1D,
    I64_1D,
    RNG,
    I64_1D,
    I64_1D,
    F64_2D,
    I64_1D,
    I64_1D,
    I64_1D,
    I64_1D,
    F64_1D,
    F64_1D,
)


@njit(SEARCH_SIG, cache=True)
def search(
    step,
    legal,
    particles,
    n_sims,
    nd,
    nmask,
    ed,
    eq,
    pq,
    ht,
    cnt,
    lkey,
    lidx,
    lmask,
    loff,
    lpool,
    fp,
    ip,
    rng,
    skey,
    sidx,
    vtab,
    st_off,
    st_nt,
    ta,
    tn,
    tr,
    tw,
):  # pragma: no cover - compiled
    """Run ``n_sims`` POMCP simulations from root ``cnt[C_ROOT]``, each from a particle drawn
    uniformly; returns the number run. Backup: G = r + gamma G up the path, running means.
    A new leaf is valued by the rollout policy, or by ``vtab[state, depth left]`` when
    ``ip[I_LEAF]`` is set and the state is in the table ``skey``/``sidx``.

    With the table on and ``ip[I_PRIOR]`` = n0 > 0, a new edge starts with n0 visits at the
    table's Q value (the mean over the root's particles at the root; the state that
    created the edge elsewhere), so an action the fully observable model prices at -100
    is not tried once at every node before the search can tell. With ``ip[I_PSTATES]`` =
    m > 1 the prior is the mean over the first m simulated states that reach the node (the
    node's belief, not one hidden state), and a reused root's priors
    are re-averaged over the new belief's particles."""
    n_state = particles.shape[1]
    n_part = particles.shape[0]
    n_act = ip[I_NACT]
    max_depth = ip[I_MAXDEPTH]
    code = ip[I_ROLLOUT]
    tries = ip[I_TRIES]
    mode = ip[I_CAND]
    gamma = fp[F_GAMMA]
    n_words = nmask.shape[1]
    use_table = ip[I_LEAF] >= 1
    leaf_table = ip[I_LEAF] == 1
    cmode = ip[I_CMODE]
    v_cols = vtab.shape[1]
    n0 = ip[I_PRIOR]
    m_prior = ip[I_PSTATES]
    blind = ip[I_LEAF] == 3
    u = np.empty(n_state, np.int64)  # blind leaves: the other particle, stepped alongside
    u2 = np.empty(n_state, np.int64)
    u_done = False
    noop = ip[I_NOOP]
    seen = np.zeros(ROLLOUT_SEEN, np.int64)
    qsum = np.zeros(n_act, np.float64)
    qcnt = np.zeros(n_act, np.int64)
    s = np.empty(n_state, np.int64)
    s2 = np.empty(n_state, np.int64)
    path_e = np.empty(max_depth + 1, np.int64)
    path_r = np.empty(max_depth + 1, np.float64)
    if cnt[C_ROOT] < 0:
        cnt[C_ROOT] = 0
        cnt[C_NODES] = 1
        nd[0, 0] = 0
        nd[0, 1] = -1
        nd[0, 2] = -1
        nd[0, 3] = 0
        for w in range(n_words):
            nmask[0, w] = np.uint64(0)
    root = cnt[C_ROOT]
    if ip[I_MERGE] == 1:  # root candidates: union over every particle of the belief
        for p in range(n_part):
            for j in range(n_state):
                s[j] = particles[p, j]
            if mode == 2:
                if nd[root, 1] == -1:
                    _add_all(root, n_act, nd, nmask, ed, eq, cnt)
            elif mode == 0:
                ent = _legal_probe(s, lkey, lidx)
                if ent < 0:
                    ent = _legal_miss(legal, s, n_act, lkey, lidx, lmask, loff, lpool, cnt)
                _merge_add(root, ent, nd, nmask, ed, eq, cnt, loff, lpool)
        if n0 > 0:  # root priors: the table's Q (or the probe reward) averaged over particles
            for p in range(n_part if use_table else min(n_part, PRIOR_PROBES)):
                for j in range(n_state):
                    s[j] = particles[p, j]
                k = state_index(s, skey, sidx) if use_table else -1
                if use_table and k < 0:
                    continue
                e = nd[root, 1]
                while e != -1:
                    if ed[e, 3] == 0 or (m_prior > 1 and ed[e, 4] > 0):
                        a = ed[e, 1]
                        if use_table:
                            q = mdp_q(k, a, max_depth, st_off, st_nt, ta, tn, tr, tw, vtab, gamma)
                        elif legal(s, a):
                            _o, q, _d = step(s, a, s2, rng)
                        else:
                            q = np.nan
                        if not np.isnan(q):
                            qsum[a] += q
                            qcnt[a] += 1
                    e = ed[e, 2]
            e = nd[root, 1]
            while e != -1:
                a = ed[e, 1]
                if qcnt[a] > 0:
                    q = qsum[a] / qcnt[a]
                    if ed[e, 3] == 0:
                        eq[e] = q
                        ed[e, 3] = n0
                        nd[root, 0] += n0
                        pq[e] = q
                        ed[e, 4] = qcnt[a]
                    elif m_prior > 1 and ed[e, 4] > 0:  # reused root: the new belief's mean
                        eq[e] += n0 * (q - pq[e]) / ed[e, 3]
                        pq[e] = q
                        ed[e, 4] = qcnt[a]
                e = ed[e, 2]
            nd[root, 3] = max(nd[root, 3], m_prior)
        ip[I_MERGE] = 0
    for _ in range(n_sims):
        p = randint(rng, n_part)
        for j in range(n_state):
            s[j] = particles[p, j]
        if blind:
            p = randint(rng, n_part)
            for j in range(n_state):
                u[j] = particles[p, j]
            u_done = False
        node = root
        depth = 0
        leaf = 0.0
        roll = False
        c = auto_c(fp, cmode)  # once per simulation (sqrt / reward spread)
        while depth < max_depth:
            ent = -1
            added = False
            if mode == 2:
                if nd[node, 1] == -1:
                    _add_all(node, n_act, nd, nmask, ed, eq, cnt)
                    added = True
            else:  # this state's legal set, merged into the node's candidates
                ent = _legal_probe(s, lkey, lidx)
                if ent < 0:
                    ent = _legal_miss(legal, s, n_act, lkey, lidx, lmask, loff, lpool, cnt)
                for w in range(n_words):
                    if lmask[ent, w] & ~nmask[node, w]:
                        _merge_add(node, ent, nd, nmask, ed, eq, cnt, loff, lpool)
                        added = True
                        break
            if added and n0 > 0:  # priors for the new edges from this state's Q values
                k = state_index(s, skey, sidx) if use_table else -1
                if k >= 0 or not use_table:
                    e = nd[node, 1]
                    while e != -1:
                        if ed[e, 3] == 0:
                            a = ed[e, 1]
                            if use_table:
                                q = mdp_q(k, a, max_depth - depth, st_off, st_nt, ta, tn, tr,
                                          tw, vtab, gamma)  # fmt: skip
                            else:  # no table: the reward of one probe step (s2 is scratch)
                                _o, q, _d = step(s, a, s2, rng)
                            if not np.isnan(q):
                                eq[e] = q
                                ed[e, 3] = n0
                                nd[node, 0] += n0
                                pq[e] = q
                                ed[e, 4] = 1
                        e = ed[e, 2]
                    if nd[node, 3] == 0:
                        nd[node, 3] = 1
            elif n0 > 0 and nd[node, 3] < m_prior:  # this state joins the priors' mean
                k = state_index(s, skey, sidx) if use_table else -1
                if k >= 0 or not use_table:
                    nd[node, 3] += 1
                    e = nd[node, 1]
                    while e != -1:
                        pn = ed[e, 4]
                        if pn > 0:
                            a = ed[e, 1]
                            if use_table:
                                q = mdp_q(k, a, max_depth - depth, st_off, st_nt, ta, tn, tr,
                                          tw, vtab, gamma)  # fmt: skip
                            else:
                                _o, q, _d = step(s, a, s2, rng)
                            if not np.isnan(q):
                                old = pq[e]
                                new = old + (q - old) / (pn + 1)
                                pq[e] = new
                                ed[e, 4] = pn + 1
                                eq[e] += n0 * (new - old) / ed[e, 3]
                        e = ed[e, 2]
            e = _select(node, nd, ed, eq, c, rng, mode == 1, ent, lmask)
            if e < 0:
                # no room for edges: estimate by a rollout; else nothing is legal: worth 0
                roll = nd[node, 1] == -1 and cnt[C_EDGES] >= ed.shape[0]
                break
            a = ed[e, 1]
            obs, r, done = step(s, a, s2, rng)
            s, s2 = s2, s
            _note_reward(fp, r)
            if blind and not u_done:
                _o, _r, u_done = step(u, a, u2, rng)
                u, u2 = u2, u
            path_e[depth] = e
            path_r[depth] = r
            depth += 1
            if done:
                break
            child = ht_find(ht, e, obs)
            if child < 0:
                n = cnt[C_NODES]
                if n < nd.shape[0] and 2 * (cnt[C_HT] + 1) <= ht.shape[0]:
                    nd[n, 0] = 0
                    nd[n, 1] = -1
                    nd[n, 2] = e
                    nd[n, 3] = 0
                    for w in range(n_words):
                        nmask[n, w] = np.uint64(0)
                    _ht_insert(ht, e, obs, n)
                    cnt[C_NODES] = n + 1
                    cnt[C_HT] += 1
                else:
                    cnt[C_FULL] += 1
                roll = True
                break
            node = child
        if roll and blind and state_index(s, skey, sidx) >= 0:
            # the table's policy for the other particle ``u``, acted out in the true state:
            # a policy that does not know the hidden state (information in the tree is worth
            # what it is); when u's policy stops first, the true state's table value ends it
            left = max_depth - depth
            disc = 1.0
            t_b = 0
            fin = False
            while t_b < left and not u_done:
                ku = state_index(u, skey, sidx)
                if ku < 0:
                    break
                a = mdp_best(ku, left - t_b, st_off, st_nt, ta, tn, tr, tw, vtab, gamma)
                if a < 0:
                    break
                obs, r, done = step(s, a, s2, rng)
                s, s2 = s2, s
                leaf += disc * r
                disc *= gamma
                t_b += 1
                if done:
                    fin = True
                    break
                _o, _r, u_done = step(u, a, u2, rng)
                u, u2 = u2, u
            if not fin and t_b < left:
                k = state_index(s, skey, sidx)
                if k >= 0:
                    rest = left - t_b
                    leaf += disc * vtab[k, rest if rest < v_cols else v_cols - 1]
            roll = False
        if roll and leaf_table:
            k = state_index(s, skey, sidx)
            if k >= 0:
                left = max_depth - depth
                leaf = vtab[k, left if left < v_cols else v_cols - 1]
                roll = False
        if roll:
            leaf = _rollout(
                step,
                legal,
                s,
                s2,
                depth,
                max_depth,
                code,
                tries,
                rng,
                n_act,
                gamma,
                lkey,
                lidx,
                lmask,
                loff,
                lpool,
                cnt,
                fp,
                noop,
                seen,
            )
        if depth > cnt[C_DEPTH]:
            cnt[C_DEPTH] = depth
        g = leaf
        for i in range(depth - 1, -1, -1):
            g = path_r[i] + gamma * g
            e = path_e[i]
            nd[ed[e, 0], 0] += 1
            n = ed[e, 3] + 1
            ed[e, 3] = n
            eq[e] += (g - eq[e]) / n
        if depth > 0:  # Welford: the spread of returns seen from the root
            gn = fp[F_GN] + 1.0
            dlt = g - fp[F_GMEAN]
            fp[F_GMEAN] += dlt / gn
            fp[F_GM2] += dlt * (g - fp[F_GMEAN])
            fp[F_GN] = gn
        cnt[C_SIMS] += 1
    return n_sims


@njit(cache=True)
def find_child(nd, ed, ht, node, action, obs):  # pragma: no cover - compiled
    """The child of ``node`` under (action, obs), or -1."""
    e = nd[node, 1]
    while e != -1:
        if ed[e, 1] == action:
            return ht_find(ht, e, obs)
        e = ed[e, 2]
    return -1


@njit(cache=True)
def root_stats(nd, ed, eq, node, q, n):  # pragma: no cover - compiled
    """Fill per-action arrays with the node's edge values and visit counts."""
    e = nd[node, 1]
    while e != -1:
        q[ed[e, 1]] = eq[e]
        n[ed[e, 1]] = ed[e, 3]
        e = ed[e, 2]


@njit(cache=True)
def reroot(new_root, nd, nmask, ed, eq, pq, ht, cnt, nmap, emap):  # pragma: no cover - compiled
    """Compact the subtree under ``new_root`` to the front of the arrays, in place.

    Children are always created after their parents, so renumbering kept nodes (and edges)
    by rank in old-id order gives new id <= old id: a forward pass never overwrites a row it
    still has to read. The child table is rebuilt from the kept (edge, obs, child) triples."""
    nn = cnt[C_NODES]
    ne = cnt[C_EDGES]
    for i in range(nn):
        nmap[i] = -1
    nmap[new_root] = 0
    k = 1
    for i in range(new_root + 1, nn):
        pe = nd[i, 2]
        if pe >= 0 and nmap[ed[pe, 0]] >= 0:
            nmap[i] = k
            k += 1
    m = 0
    for e in range(ne):
        if nmap[ed[e, 0]] >= 0:
            emap[e] = m
            m += 1
        else:
            emap[e] = -1
    for e in range(ne):
        t = emap[e]
        if t >= 0:
            node = nmap[ed[e, 0]]
            a = ed[e, 1]
            nxt = ed[e, 2]
            vis = ed[e, 3]
            pn = ed[e, 4]
            q = eq[e]
            p = pq[e]
            ed[t, 0] = node
            ed[t, 1] = a
            ed[t, 2] = emap[nxt] if nxt >= 0 else -1
            ed[t, 3] = vis
            ed[t, 4] = pn
            eq[t] = q
            pq[t] = p
    for i in range(new_root, nn):
        t = nmap[i]
        if t >= 0:
            vis = nd[i, 0]
            first = nd[i, 1]
            pe = nd[i, 2]
            ps = nd[i, 3]
            nd[t, 0] = vis
            nd[t, 1] = emap[first] if first >= 0 else -1
            nd[t, 2] = emap[pe] if (pe >= 0 and i != new_root) else -1
            nd[t, 3] = ps
            for w in range(nmask.shape[1]):
                nmask[t, w] = nmask[i, w]
    keep = np.empty((cnt[C_HT], 3), np.int64)
    h = 0
    for i in range(ht.shape[0]):
        e = ht[i, 0]
        if e >= 0 and emap[e] >= 0:
            keep[h, 0] = emap[e]
            keep[h, 1] = ht[i, 1]
            keep[h, 2] = nmap[ht[i, 2]]
            h += 1
        ht[i, 0] = -1
    for j in range(h):
        _ht_insert(ht, keep[j, 0], keep[j, 1], keep[j, 2])
    cnt[C_NODES] = k
    cnt[C_EDGES] = m
    cnt[C_HT] = h
    cnt[C_ROOT] = 0
    return k


# ---- the mdp leaf value (``mdp_heuristic``), here so that one file's hash covers every
# cached kernel that shares these helpers (numba.md pitfall g) --------------------------------
# mc[] slots: states, transitions, status (0 ok, 1 overflow), states already expanded
M_STATES, M_TRANS, M_STATUS, M_DONE = range(4)
N_MC = 4


EXTEND_SIG = types.int64(
    STEP_FT, LEGAL_FT, I64_2D, types.int64, types.int64, types.float64, types.int64,
    I64_1D, I64_1D, U64_2D, I64_2D, I64_1D, I64_1D,
    I64_2D, I64_1D, I64_1D, I64_1D, I64_1D, I64_1D, I64_1D, F64_1D, F64_1D, F64_2D, I64_1D,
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
    st_nt,
    ta,
    tn,
    tr,
    tw,
    vtab,
    mc,
):  # pragma: no cover - compiled
    """Add ``roots`` and everything reachable from them, then redo value iteration when
    anything was added. Returns the number of states, or -1 once the tables overflowed.

    Each (state, legal action) is drawn ``samples`` times; equal outcomes (next state,
    reward) are merged into one transition of weight count / samples, so a deterministic
    action costs one transition. State i owns transitions ``st_off[i] .. + st_nt[i]``,
    grouped by action ``ta``. V[i, 0] = 0; V[i, h] = max over a of sum w (r + gamma
    V[i', h - 1]), terminal successors (i' = -1) worth 0 after their reward; no legal
    action: V = 0."""
    if mc[M_STATUS] != 0:
        return -1
    size = states.shape[1]
    rng = np.zeros(1, np.uint64)
    s = np.empty(size, np.int64)
    s2 = np.empty(size, np.int64)
    before = mc[M_STATES]
    inv = 1.0 / samples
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
        for jj in range(na):
            a = lpool[off + jj]  # read before stepping: a miss may rewrite the scratch row
            first = t
            for _ in range(samples):
                _obs, r, done = step(s, a, s2, rng)
                nxt = -1
                if not done:
                    nxt = _insert(s2, states, skey, sidx, mc)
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
        st_nt[i] = t - st_off[i]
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
            best, ba = _q_best(k, h - 1, st_off, st_nt, ta, tn, tr, tw, vtab, gamma)
            vtab[k, h] = best if ba >= 0 else 0.0
    return n


@njit(cache=True)
def mdp_q_py(k, a, left, st_off, st_nt, ta, tn, tr, tw, vtab, gamma):  # pragma: no cover
    """``mdp_q`` for the Python side (tests, ``MDPHeuristic.q``)."""
    return mdp_q(k, a, left, st_off, st_nt, ta, tn, tr, tw, vtab, gamma)
