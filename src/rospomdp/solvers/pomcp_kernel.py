"""The POMCP search kernel: one cached numba function shared by every compiled model.

The model's ``step``/``legal`` arrive as first-class functions (``types.FunctionType``,
shared/notes/numba.md pattern B), so the kernel compiles once and loads from the disk cache in
milliseconds for any model (``kernel_cache``: the cache key covers every source file). The tree
is a named tuple of flat arrays (``TreeArrays``; ``pomcp.Tree`` allocates it):

* nodes ``nd[M, ND_*]`` = (visits, first edge, parent edge, states averaged into the node's
  priors) and ``nmask[M, W]``, the bitset of the node's candidate actions (one edge per
  candidate);
* edges ``ed[E, ED_*]`` = (node, action, next edge of the node, visits, states averaged into
  the edge's prior), ``eq[E]`` the mean return of taking the action at the node (virtual prior
  visits included) and ``pq[E]`` the edge's prior value (a linked list per node: a node's
  candidate set grows as new states reach it);
* children ``ht[H, HT_*]`` = (edge, obs, child): open addressing, linear probing, load <= 1/2;
* counters ``cnt[C_*]``.

The legal-action cache and the MDP table are ``tables.LegalCache`` / ``tables.MDPTable``. All
randomness is the caller's SplitMix64 stream, so N simulations give the same tree whether run
in one call or in many batches.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types

from rospomdp.compile.api import LEGAL_FT, RNG, STEP_FT
from rospomdp.compile.rng import randint
from rospomdp.solvers.kernel_cache import kernel
from rospomdp.solvers.tables import (
    F64_1D,
    I64_1D,
    I64_2D,
    LEGAL_CACHE_T,
    MDP_TABLE_T,
    U64_2D,
    hash_state,
    legal_entry,
    legal_miss,
    legal_probe,
    mdp_best,
    mdp_q,
    state_index,
    value_at,
)

# node columns: visits, first edge, parent edge, states averaged into the node's priors
ND_VISITS, ND_FIRST, ND_PARENT, ND_PSTATES = range(4)
N_ND = 4
# edge columns: node, action, next edge of the node, visits, states averaged into the prior
ED_NODE, ED_ACT, ED_NEXT, ED_VISITS, ED_PSTATES = range(5)
N_ED = 5
# child table columns
HT_EDGE, HT_OBS, HT_CHILD = range(3)
# cnt[] slots
C_NODES, C_EDGES, C_ROOT, C_HT, C_SIMS, C_DEPTH, C_FULL = range(7)
N_CNT = 7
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


class TreeArrays(NamedTuple):
    nd: np.ndarray
    nmask: np.ndarray
    ed: np.ndarray
    eq: np.ndarray
    pq: np.ndarray
    ht: np.ndarray
    cnt: np.ndarray


TREE_T = types.NamedTuple((I64_2D, U64_2D, I64_2D, F64_1D, F64_1D, I64_2D, I64_1D), TreeArrays)


# ---- child table ----------------------------------------------------------------------------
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
        k = ht[i, HT_EDGE]
        if k == -1:
            return -1
        if k == e and ht[i, HT_OBS] == obs:
            return ht[i, HT_CHILD]
        i = (i + 1) & mask


@njit
def _ht_insert(ht, e, obs, child):  # pragma: no cover - compiled
    mask = ht.shape[0] - 1
    i = _ht_slot(e, obs, mask)
    while ht[i, HT_EDGE] != -1:
        i = (i + 1) & mask
    ht[i, HT_EDGE] = e
    ht[i, HT_OBS] = obs
    ht[i, HT_CHILD] = child


# ---- nodes and edges ------------------------------------------------------------------------
@njit(inline="always")
def _init_node(n, parent_edge, nd, nmask):  # pragma: no cover - compiled
    nd[n, ND_VISITS] = 0
    nd[n, ND_FIRST] = -1
    nd[n, ND_PARENT] = parent_edge
    nd[n, ND_PSTATES] = 0
    for w in range(nmask.shape[1]):
        nmask[n, w] = np.uint64(0)


@njit
def _new_child(e, obs, tree):  # pragma: no cover - compiled
    """A node under (edge, obs) if the tree has room (else counted in ``C_FULL``)."""
    nd, nmask, ht, cnt = tree.nd, tree.nmask, tree.ht, tree.cnt
    n = cnt[C_NODES]
    if n < nd.shape[0] and 2 * (cnt[C_HT] + 1) <= ht.shape[0]:
        _init_node(n, e, nd, nmask)
        _ht_insert(ht, e, obs, n)
        cnt[C_NODES] = n + 1
        cnt[C_HT] += 1
    else:
        cnt[C_FULL] += 1


@njit
def _add_edge(node, a, tree):  # pragma: no cover - compiled
    nd, nmask, ed, eq, cnt = tree.nd, tree.nmask, tree.ed, tree.eq, tree.cnt
    e = cnt[C_EDGES]
    if e >= ed.shape[0]:
        cnt[C_FULL] += 1
        return False
    cnt[C_EDGES] = e + 1
    ed[e, ED_NODE] = node
    ed[e, ED_ACT] = a
    ed[e, ED_NEXT] = nd[node, ND_FIRST]
    ed[e, ED_VISITS] = 0
    ed[e, ED_PSTATES] = 0
    eq[e] = 0.0
    nd[node, ND_FIRST] = e
    nmask[node, a >> 6] |= _ONE << np.uint64(a & 63)
    return True


@njit
def _merge_add(node, ent, tree, lc):  # pragma: no cover - compiled
    """Add an edge for each action of cache entry ``ent`` the node does not have yet."""
    nmask = tree.nmask
    off = lc.off[ent, 0]
    for j in range(lc.off[ent, 1]):
        a = lc.pool[off + j]
        if (nmask[node, a >> 6] >> np.uint64(a & 63)) & _ONE == 0:
            if not _add_edge(node, a, tree):
                return


@njit
def _add_all(node, n_act, tree):  # pragma: no cover - compiled
    if tree.nd[node, ND_FIRST] != -1:
        return
    for a in range(n_act - 1, -1, -1):
        if not _add_edge(node, a, tree):
            return


# ---- selection and the exploration constant -------------------------------------------------
@njit(inline="always")
def _eligible(e, ed, only_state, ent, lmask):  # pragma: no cover - compiled
    if not only_state:
        return True
    a = ed[e, ED_ACT]
    return (lmask[ent, a >> 6] >> np.uint64(a & 63)) & _ONE == _ONE


@njit(inline="always")
def _select(node, nd, ed, eq, c, rng, only_state, ent, lmask):  # pragma: no cover
    """UCB1: an untried candidate first (uniformly), else argmax Q + c sqrt(ln N / n)."""
    n_unv = 0
    n_cand = 0
    e = nd[node, ND_FIRST]
    while e != -1:
        if _eligible(e, ed, only_state, ent, lmask):
            n_cand += 1
            if ed[e, ED_VISITS] == 0:
                n_unv += 1
        e = ed[e, ED_NEXT]
    if n_cand == 0:
        return -1
    if n_unv > 0:
        k = randint(rng, n_unv)
        e = nd[node, ND_FIRST]
        while True:
            if ed[e, ED_VISITS] == 0 and _eligible(e, ed, only_state, ent, lmask):
                if k == 0:
                    return e
                k -= 1
            e = ed[e, ED_NEXT]
    log_n = np.log(max(nd[node, ND_VISITS], 1))
    best = _NEG_INF
    be = -1
    e = nd[node, ND_FIRST]
    while e != -1:
        if _eligible(e, ed, only_state, ent, lmask):
            v = eq[e] + c * np.sqrt(log_n / ed[e, ED_VISITS])
            if v > best:
                best = v
                be = e
        e = ed[e, ED_NEXT]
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
def _note_return(fp, g):  # pragma: no cover - compiled
    """Welford: the spread of the returns seen from the root (``I_CMODE`` 1)."""
    gn = fp[F_GN] + 1.0
    dlt = g - fp[F_GMEAN]
    fp[F_GMEAN] += dlt / gn
    fp[F_GM2] += dlt * (g - fp[F_GMEAN])
    fp[F_GN] = gn


# ---- priors: a new edge's virtual visits at a value from the model ----------------------------
@njit
def _prior_value(step, legal, s, s2, rng, a, left, k, tab, gamma, check_legal):  # pragma: no cover
    """The prior of action ``a`` in state ``s`` (table index ``k``; -1: no table): the
    table's Q with ``left`` steps to go, else the reward of one probe step (``s2`` is
    scratch; with ``check_legal`` an illegal action gets no prior). NaN: no prior."""
    if k >= 0:
        return mdp_q(k, a, left, tab, gamma)
    if check_legal and not legal(s, a):
        return np.nan
    _o, q, _d = step(s, a, s2, rng)
    return q


@njit(inline="always")
def _start_prior(node, e, q, count, n0, nd, ed, eq, pq):  # pragma: no cover - compiled
    """Edge ``e`` starts at prior ``q`` (a mean over ``count`` states) with n0 visits."""
    eq[e] = q
    ed[e, ED_VISITS] = n0
    nd[node, ND_VISITS] += n0
    pq[e] = q
    ed[e, ED_PSTATES] = count


@njit(inline="always")
def _move_prior(e, new, count, n0, ed, eq, pq):  # pragma: no cover - compiled
    """Replace edge ``e``'s prior (now a mean over ``count`` states) by ``new``: its n0
    virtual visits move the running mean by n0 (new - old) / visits."""
    eq[e] += n0 * (new - pq[e]) / ed[e, ED_VISITS]
    pq[e] = new
    ed[e, ED_PSTATES] = count


@njit
def _node_priors(
    step, legal, s, s2, rng, node, left, k, tab, gamma, n0, join, tree
):  # pragma: no cover
    """The priors of ``node``'s edges from the state ``s`` that just reached it: new edges
    (no visits yet) start at its values; with ``join`` this state instead enters the mean of
    every edge that has a prior."""
    nd, ed, eq, pq = tree.nd, tree.ed, tree.eq, tree.pq
    e = nd[node, ND_FIRST]
    while e != -1:
        pn = ed[e, ED_PSTATES]
        if (ed[e, ED_VISITS] == 0) if not join else (pn > 0):
            a = ed[e, ED_ACT]
            q = _prior_value(step, legal, s, s2, rng, a, left, k, tab, gamma, False)
            if not np.isnan(q):
                if join:
                    _move_prior(e, pq[e] + (q - pq[e]) / (pn + 1), pn + 1, n0, ed, eq, pq)
                else:
                    _start_prior(node, e, q, 1, n0, nd, ed, eq, pq)
        e = ed[e, ED_NEXT]


@njit
def _root_setup(step, legal, particles, s, s2, rng, tree, lc, tab, gamma, ip):  # pragma: no cover
    """A new search from a new belief: the root's candidates are the union over every
    particle (``I_CAND`` 0; every action in mode 2), and its priors the mean over the
    particles of the table's Q (or of the probe reward, up to ``PRIOR_PROBES`` particles);
    with ``I_PSTATES`` > 1 a reused root's priors are re-averaged over the new particles."""
    nd, ed, eq, pq = tree.nd, tree.ed, tree.eq, tree.pq
    n_part, n_state = particles.shape[0], particles.shape[1]
    n_act = ip[I_NACT]
    mode = ip[I_CAND]
    n0 = ip[I_PRIOR]
    m_prior = ip[I_PSTATES]
    use_table = ip[I_LEAF] >= 1
    max_depth = ip[I_MAXDEPTH]
    root = tree.cnt[C_ROOT]
    for p in range(n_part):
        for j in range(n_state):
            s[j] = particles[p, j]
        if mode == 2:
            _add_all(root, n_act, tree)
        elif mode == 0:
            _merge_add(root, legal_entry(legal, s, n_act, lc), tree, lc)
    if n0 == 0:
        return
    qsum = np.zeros(n_act, np.float64)
    qcnt = np.zeros(n_act, np.int64)
    for p in range(n_part if use_table else min(n_part, PRIOR_PROBES)):
        for j in range(n_state):
            s[j] = particles[p, j]
        k = state_index(s, tab.skey, tab.sidx) if use_table else -1
        if use_table and k < 0:
            continue
        e = nd[root, ND_FIRST]
        while e != -1:
            if ed[e, ED_VISITS] == 0 or (m_prior > 1 and ed[e, ED_PSTATES] > 0):
                a = ed[e, ED_ACT]
                q = _prior_value(step, legal, s, s2, rng, a, max_depth, k, tab, gamma, True)
                if not np.isnan(q):
                    qsum[a] += q
                    qcnt[a] += 1
            e = ed[e, ED_NEXT]
    e = nd[root, ND_FIRST]
    while e != -1:
        a = ed[e, ED_ACT]
        if qcnt[a] > 0:
            q = qsum[a] / qcnt[a]
            if ed[e, ED_VISITS] == 0:
                _start_prior(root, e, q, qcnt[a], n0, nd, ed, eq, pq)
            elif m_prior > 1 and ed[e, ED_PSTATES] > 0:  # reused root: the new belief's mean
                _move_prior(e, q, qcnt[a], n0, ed, eq, pq)
        e = ed[e, ED_NEXT]
    nd[root, ND_PSTATES] = max(nd[root, ND_PSTATES], m_prior)


# ---- leaves -----------------------------------------------------------------------------------
@njit(inline="always")
def _seen_slot(seen, s):  # pragma: no cover - compiled
    """(hash, slot) of state ``s`` in a rollout's visited set ``seen`` (open addressing,
    linear probe; 0 marks an empty slot, hashes are odd): the slot holds ``hash`` if
    the state was seen, else it is the empty slot where it would go."""
    h = hash_state(s) | 1
    m = seen.shape[0] - 1
    i = h & m
    while seen[i] != 0 and seen[i] != h:
        i = (i + 1) & m
    return h, i


@njit
def _rollout(step, legal, s, s2, depth, max_depth, pol, rng, lc, fp, seen):  # pragma: no cover
    """Discounted return of the default policy from ``s`` until ``max_depth`` or done; the
    final state is left in ``s2`` when an odd number of steps was taken, else in ``s``.
    ``pol`` = (code, legal tries, actions, discount, no-op redraws).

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
    code, tries, n_act, gamma, noop = pol
    g = 0.0
    disc = 1.0
    redraws = 0
    best_a = -1  # the best-rewarded redrawn action of this step
    best_r = _NEG_INF
    n_seen = 0
    h = 0
    i = 0
    if noop > 0:  # record the start state
        h = hash_state(s) | 1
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
                ent = legal_probe(s, lc.key, lc.idx)
                if ent < 0:
                    ent = legal_miss(legal, s, n_act, lc)
                k = lc.off[ent, 1]
                if k == 0:
                    break  # nothing legal: the rollout ends here
                a = lc.pool[lc.off[ent, 0] + randint(rng, k)]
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


@njit
def _blind_leaf(step, s, s2, u, u2, u_done, left, tab, gamma, rng):  # pragma: no cover
    """The table's policy for the other particle ``u``, acted out in the true state ``s``:
    a policy that does not know the hidden state (information in the tree is worth what it
    is); when u's policy stops first, the true state's table value ends it."""
    leaf = 0.0
    disc = 1.0
    t_b = 0
    fin = False
    while t_b < left and not u_done:
        ku = state_index(u, tab.skey, tab.sidx)
        if ku < 0:
            break
        a = mdp_best(ku, left - t_b, tab, gamma)
        if a < 0:
            break
        _obs, r, done = step(s, a, s2, rng)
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
        k = state_index(s, tab.skey, tab.sidx)
        if k >= 0:
            leaf += disc * value_at(tab, k, left - t_b)
    return leaf


@njit  # lazy and uncached: only the tests call it, so users never pay its compile
def rollout_successors(
    step, legal, s0, n_act, code, tries, rng, lc, out, rets, noop=0
):  # pragma: no cover
    """``out.shape[0]`` one-step rollouts from ``s0``, successor states in ``out`` and rewards
    in ``rets`` (drives the real rollout code, for the policy's statistical tests)."""
    fp = np.zeros(N_FP, np.float64)
    seen = np.zeros(ROLLOUT_SEEN, np.int64)
    s = np.empty(s0.shape[0], np.int64)
    s2 = np.empty(s0.shape[0], np.int64)
    pol = (code, tries, n_act, 1.0, noop)
    for i in range(out.shape[0]):
        for j in range(s0.shape[0]):
            s[j] = s0[j]
            s2[j] = s0[j]
        rets[i] = _rollout(step, legal, s, s2, 0, 1, pol, rng, lc, fp, seen)
        for j in range(s0.shape[0]):
            out[i, j] = s2[j]


# ---- the search -------------------------------------------------------------------------------
SEARCH_SIG = types.int64(
    STEP_FT, LEGAL_FT, I64_2D, types.int64, TREE_T, LEGAL_CACHE_T, MDP_TABLE_T, F64_1D, I64_1D, RNG
)


@kernel(SEARCH_SIG, nogil=True)
def search(step, legal, particles, n_sims, tree, lc, tab, fp, ip, rng):  # pragma: no cover
    """Run ``n_sims`` POMCP simulations from root ``cnt[C_ROOT]``, each from a particle drawn
    uniformly; returns the number run. Backup: G = r + gamma G up the path, running means.
    A new leaf is valued by the rollout policy, or by the table's ``V[state, depth left]``
    when ``ip[I_LEAF]`` is 1 and the state is in it.

    With ``ip[I_PRIOR]`` = n0 > 0, a new edge starts with n0 visits at the table's Q value
    (the mean over the root's particles at the root; the state that created the edge
    elsewhere), so an action the fully observable model prices at -100 is not tried once at
    every node before the search can tell. With ``ip[I_PSTATES]`` = m > 1 the prior is the
    mean over the first m simulated states that reach the node (the node's belief, not one
    hidden state), and a reused root's priors are re-averaged over the new belief's
    particles. The GIL is released: root-parallel workers search their own trees at once."""
    nd, nmask, ed, eq, pq, ht, cnt = tree
    lmask = lc.mask
    n_state = particles.shape[1]
    n_part = particles.shape[0]
    n_act = ip[I_NACT]
    max_depth = ip[I_MAXDEPTH]
    mode = ip[I_CAND]
    gamma = fp[F_GAMMA]
    n_words = nmask.shape[1]
    use_table = ip[I_LEAF] >= 1
    leaf_table = ip[I_LEAF] == 1
    blind = ip[I_LEAF] == 3
    cmode = ip[I_CMODE]
    n0 = ip[I_PRIOR]
    m_prior = ip[I_PSTATES]
    pol = (ip[I_ROLLOUT], ip[I_TRIES], n_act, gamma, ip[I_NOOP])
    u = np.empty(n_state, np.int64)  # blind leaves: the other particle, stepped alongside
    u2 = np.empty(n_state, np.int64)
    u_done = False
    seen = np.zeros(ROLLOUT_SEEN, np.int64)
    s = np.empty(n_state, np.int64)
    s2 = np.empty(n_state, np.int64)
    path_e = np.empty(max_depth + 1, np.int64)
    path_r = np.empty(max_depth + 1, np.float64)
    if cnt[C_ROOT] < 0:
        cnt[C_ROOT] = 0
        cnt[C_NODES] = 1
        _init_node(0, -1, nd, nmask)
    root = cnt[C_ROOT]
    if ip[I_MERGE] == 1:
        _root_setup(step, legal, particles, s, s2, rng, tree, lc, tab, gamma, ip)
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
                if nd[node, ND_FIRST] == -1:
                    _add_all(node, n_act, tree)
                    added = True
            else:  # this state's legal set, merged into the node's candidates
                ent = legal_probe(s, lc.key, lc.idx)
                if ent < 0:
                    ent = legal_miss(legal, s, n_act, lc)
                for w in range(n_words):
                    if lmask[ent, w] & ~nmask[node, w]:
                        _merge_add(node, ent, tree, lc)
                        added = True
                        break
            if n0 > 0 and (added or nd[node, ND_PSTATES] < m_prior):
                # new edges start at this state's values, or this state joins their mean
                k = state_index(s, tab.skey, tab.sidx) if use_table else -1
                if k >= 0 or not use_table:
                    left = max_depth - depth
                    if added:
                        _node_priors(step, legal, s, s2, rng, node, left, k, tab, gamma, n0,
                                     False, tree)  # fmt: skip
                        if nd[node, ND_PSTATES] == 0:
                            nd[node, ND_PSTATES] = 1
                    else:
                        nd[node, ND_PSTATES] += 1
                        _node_priors(step, legal, s, s2, rng, node, left, k, tab, gamma, n0,
                                     True, tree)  # fmt: skip
            e = _select(node, nd, ed, eq, c, rng, mode == 1, ent, lmask)
            if e < 0:
                # no room for edges: estimate by a rollout; else nothing is legal: worth 0
                roll = nd[node, ND_FIRST] == -1 and cnt[C_EDGES] >= ed.shape[0]
                break
            a = ed[e, ED_ACT]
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
                _new_child(e, obs, tree)
                roll = True
                break
            node = child
        if roll and blind and state_index(s, tab.skey, tab.sidx) >= 0:
            leaf = _blind_leaf(step, s, s2, u, u2, u_done, max_depth - depth, tab, gamma, rng)
            roll = False
        if roll and leaf_table:
            k = state_index(s, tab.skey, tab.sidx)
            if k >= 0:
                leaf = value_at(tab, k, max_depth - depth)
                roll = False
        if roll:
            leaf = _rollout(step, legal, s, s2, depth, max_depth, pol, rng, lc, fp, seen)
        if depth > cnt[C_DEPTH]:
            cnt[C_DEPTH] = depth
        g = leaf
        for i in range(depth - 1, -1, -1):
            g = path_r[i] + gamma * g
            e = path_e[i]
            nd[ed[e, ED_NODE], ND_VISITS] += 1
            n = ed[e, ED_VISITS] + 1
            ed[e, ED_VISITS] = n
            eq[e] += (g - eq[e]) / n
        if depth > 0:
            _note_return(fp, g)
        cnt[C_SIMS] += 1
    return n_sims


# ---- the tree between decisions -----------------------------------------------------------
@njit(cache=True)
def find_child(nd, ed, ht, node, action, obs):  # pragma: no cover - compiled
    """The child of ``node`` under (action, obs), or -1."""
    e = nd[node, ND_FIRST]
    while e != -1:
        if ed[e, ED_ACT] == action:
            return ht_find(ht, e, obs)
        e = ed[e, ED_NEXT]
    return -1


@njit(cache=True)
def root_stats(nd, ed, eq, node, q, n):  # pragma: no cover - compiled
    """Fill per-action arrays with the node's edge values and visit counts."""
    e = nd[node, ND_FIRST]
    while e != -1:
        q[ed[e, ED_ACT]] = eq[e]
        n[ed[e, ED_ACT]] = ed[e, ED_VISITS]
        e = ed[e, ED_NEXT]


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
        pe = nd[i, ND_PARENT]
        if pe >= 0 and nmap[ed[pe, ED_NODE]] >= 0:
            nmap[i] = k
            k += 1
    m = 0
    for e in range(ne):
        if nmap[ed[e, ED_NODE]] >= 0:
            emap[e] = m
            m += 1
        else:
            emap[e] = -1
    for e in range(ne):
        t = emap[e]
        if t >= 0:
            nxt = ed[e, ED_NEXT]
            node = nmap[ed[e, ED_NODE]]
            for col in range(N_ED):
                ed[t, col] = ed[e, col]
            ed[t, ED_NODE] = node
            ed[t, ED_NEXT] = emap[nxt] if nxt >= 0 else -1
            eq[t] = eq[e]
            pq[t] = pq[e]
    for i in range(new_root, nn):
        t = nmap[i]
        if t >= 0:
            first = nd[i, ND_FIRST]
            pe = nd[i, ND_PARENT]
            for col in range(N_ND):
                nd[t, col] = nd[i, col]
            nd[t, ND_FIRST] = emap[first] if first >= 0 else -1
            nd[t, ND_PARENT] = emap[pe] if (pe >= 0 and i != new_root) else -1
            for w in range(nmask.shape[1]):
                nmask[t, w] = nmask[i, w]
    keep = np.empty((cnt[C_HT], 3), np.int64)
    h = 0
    for i in range(ht.shape[0]):
        e = ht[i, HT_EDGE]
        if e >= 0 and emap[e] >= 0:
            keep[h, HT_EDGE] = emap[e]
            keep[h, HT_OBS] = ht[i, HT_OBS]
            keep[h, HT_CHILD] = nmap[ht[i, HT_CHILD]]
            h += 1
        ht[i, HT_EDGE] = -1
    for j in range(h):
        _ht_insert(ht, keep[j, HT_EDGE], keep[j, HT_OBS], keep[j, HT_CHILD])
    cnt[C_NODES] = k
    cnt[C_EDGES] = m
    cnt[C_HT] = h
    cnt[C_ROOT] = 0
    return k
