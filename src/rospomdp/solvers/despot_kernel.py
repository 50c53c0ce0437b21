"""The AR-DESPOT kernel (Ye, Somani, Hsu & Lee, JAIR 2017): one cached numba function for
every compiled model, like the POMCP kernel.

A *scenario* is a root state and a random stream: scenario ``i`` steps at depth ``d`` with the
stream state ``scenario_stream(seed, i, d)``, so every policy sees the same outcomes for it
(the compiled step draws only from the stream it is given). The sparse belief tree
(``DespotTree``) keeps, per belief node ``b``, the scenarios that reach it (a block of the pool
``pid``/``pst``: scenario ids and their states) and per action node ``(b, a)`` its children,
one per observation. Bounds per node: ``U`` (the mean over the node's scenarios of an upper
bound of their value), ``l0`` (the weighted value of the default policy), ``mu`` / ``l`` (upper
/ lower bounds of the regularised weighted value), backed up as in the paper:

    rho(b, a) = (gamma^depth / K) sum_scenarios r - lambda
    mu(b) = max(l0(b), max_a rho(b, a) + sum_children mu(b'))    (l likewise)

A trial descends by the action of the largest ``mu`` and the child of the largest weighted
excess uncertainty ``E(b') = mu - l - (|scenarios(b')| / K) xi (mu(root) - l(root))``, prunes
by the regularisation (``_prune``), expands the leaf it reaches and backs up the path.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, types

from rospomdp.compile.api import LEGAL_FT, STEP_FT
from rospomdp.compile.rng import mix64, randint
from rospomdp.solvers.kernel_cache import kernel
from rospomdp.solvers.tables import (
    ABSTRACT_TABLE_T,
    F64_1D,
    F64_2D,
    I64_1D,
    I64_2D,
    LEGAL_CACHE_T,
    MDP_TABLE_T,
    abstract_value,
    legal_entry,
    mdp_best,
    state_index,
    value_at,
)

# belief node int columns: parent action node, depth, pool offset, scenarios, first action
# node (-1: not expanded), action nodes, observation
B_PARENT, B_DEPTH, B_OFF, B_N, B_FIRST, B_NA, B_OBS = range(7)
N_BI = 7
# belief node float columns: upper bound (mean per scenario), weighted default value,
# regularised upper / lower bounds
B_U, B_L0, B_MU, B_L = range(4)
N_BF = 4
# action node int columns: belief node, action, first child, children, trials through it
A_NODE, A_ACT, A_FIRST, A_NC, A_VISITS = range(5)
N_AI = 5
# action node float columns: rho, sum of the scenarios' rewards, mu, l
A_RHO, A_RSUM, A_MU, A_L = range(4)
N_AF = 4
# cnt[] slots: belief nodes, action nodes, pool rows, trials, steps taken, max depth,
# refused expansions (tree or pool full), child-id scratch rows in use
C_NODES, C_ANODES, C_POOL, C_TRIALS, C_STEPS, C_DEPTH, C_FULL = range(7)
N_CNT = 7
# fp[] slots: discount, lambda, xi, the per-step reward bound of the upper bound without a
# table, the model's invalid-action penalty (kept for the record), the root gap that ends
# the search
F_GAMMA, F_LAMBDA, F_XI, F_RMAX, F_INVALID, F_EPS = range(6)
N_FP = 6
# ip[] slots: max depth, actions, scenarios K, lower bound (LOWER_* code), legal tries
I_DEPTH, I_NACT, I_K, I_LOWER, I_TRIES = range(5)
N_IP = 5
#: lower-bound policies, a bit set (a node's lower bound is the best of those set): the
#: table's best action for the first running scenario, played in all of them (a policy that
#: does not know the hidden state; without a table: random-legal rollouts instead),
#: random-legal rollouts per scenario, the best single action repeated in every scenario
LOWER_TABLE, LOWER_ROLLOUT, LOWER_REPEAT = 1, 2, 4

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_DEPTH_MUL = np.uint64(0xD1B54A32D192ED03)


class DespotTree(NamedTuple):
    bi: np.ndarray
    bf: np.ndarray
    ai: np.ndarray
    af: np.ndarray
    pid: np.ndarray
    pst: np.ndarray
    cnt: np.ndarray


DESPOT_TREE_T = types.NamedTuple(
    (I64_2D, F64_2D, I64_2D, F64_2D, I64_1D, I64_2D, I64_1D), DespotTree
)


@njit(inline="always")
def scenario_stream(rng, seed, i, d):  # pragma: no cover - compiled
    """Set ``rng`` to scenario ``i``'s stream at depth ``d`` (counter-based: a pure function
    of (seed, i, d), so every path through the tree sees the same draws for the scenario)."""
    rng[0] = mix64(mix64(seed + np.uint64(i) * _GOLDEN) + np.uint64(d) * _DEPTH_MUL)


# ---- bounds of a new node ---------------------------------------------------------------------
@njit
def _upper(tab, ab, s, left, fp):  # pragma: no cover - compiled
    """An upper bound of state ``s``'s value with ``left`` steps to go: the fully observable
    MDP value when ``s`` is in the table, else the smaller of the additive abstraction's
    bound (``tables.abstract_value``; +inf without one) and
    ``max(Rmax, 0) (1 - gamma^left) / (1 - gamma)``."""
    if left <= 0:
        return 0.0
    k = state_index(s, tab.skey, tab.sidx)
    if k >= 0:
        return value_at(tab, k, left)
    gamma = fp[F_GAMMA]
    r = max(fp[F_RMAX], 0.0)
    if gamma >= 1.0:
        u = r * left
    else:
        u = r * (1.0 - gamma**left) / (1.0 - gamma)
    return min(u, abstract_value(ab, s, left))


@njit
def _rollout_value(
    step, legal, s, s2, sid, seed, d0, dmax, n_act, tries, gamma, lc, rng, cnt
):  # pragma: no cover
    """Return of a random-legal policy for scenario ``sid`` from depth ``d0`` (its actions
    drawn from the scenario's own stream, so the estimate is the scenario's, fixed)."""
    gamma_t = 1.0
    g = 0.0
    for d in range(d0, dmax):
        scenario_stream(rng, seed, sid, d)
        a = -1
        for _ in range(tries):
            b = randint(rng, n_act)
            if legal(s, b):
                a = b
                break
        if a < 0:
            ent = legal_entry(legal, s, n_act, lc)
            k = lc.off[ent, 1]
            if k == 0:
                break
            a = lc.pool[lc.off[ent, 0] + randint(rng, k)]
        _o, r, done = step(s, a, s2, rng)
        cnt[C_STEPS] += 1
        g += gamma_t * r
        if done:
            break
        for j in range(s.shape[0]):
            s[j] = s2[j]
        gamma_t *= gamma
    return g


@njit
def _table_policy_value(
    step, ids, states, n, d0, seed, tab, fp, ip, live, nxt, rng, cnt
):  # pragma: no cover
    """Mean return over scenarios ``ids[:n]`` (states ``states[:n]``, overwritten) of the
    policy that plays, at each step, the MDP table's best action for the first scenario still
    running, in every scenario. It picks actions from the scenarios as a set (not from the
    true one), so it is a real policy of the belief and its value a lower bound; following one
    scenario's optimal path, it commits and ends (a blind mean-Q policy can walk in circles)."""
    gamma = fp[F_GAMMA]
    dmax = ip[I_DEPTH]
    total = 0.0
    disc = 1.0
    for j in range(n):
        live[j] = 1
    lead = 0
    for d in range(d0, dmax):
        while lead < n and live[lead] == 0:
            lead += 1
        if lead == n:
            break
        k = state_index(states[lead], tab.skey, tab.sidx)
        if k < 0:
            break
        ba = mdp_best(k, dmax - d, tab, gamma)
        if ba < 0:
            break
        for j in range(lead, n):
            if live[j] == 0:
                continue
            scenario_stream(rng, seed, ids[j], d)
            _o, r, done = step(states[j], ba, nxt, rng)
            cnt[C_STEPS] += 1
            total += disc * r
            if done:
                live[j] = 0
            else:
                for c in range(states.shape[1]):
                    states[j, c] = nxt[c]
        disc *= gamma
    return total / n


@njit
def _repeat_value(
    step, legal, ids, states, n, d0, seed, fp, ip, lc, s1, s2, cand, rng, cnt
):  # pragma: no cover
    """The best over actions ``a`` (legal in some scenario) of the mean over scenarios
    ``ids[:n]`` (states ``states[:n]``) of the return of playing ``a`` at every step: a policy
    that ignores every observation, so its value is a lower bound of the node's. A scenario
    whose state an action leaves unchanged has reached a fixed point of that action: its
    remaining steps repeat the step's reward (exact when that self-loop's reward is fixed, as
    for a wall, a check, a sense or an invalid action), so a repeat costs a few steps, not
    the depth left."""
    n_act = ip[I_NACT]
    dmax = ip[I_DEPTH]
    gamma = fp[F_GAMMA]
    for a in range(n_act):
        cand[a] = 0.0
    for j in range(n):
        ent = legal_entry(legal, states[j], n_act, lc)
        o = lc.off[ent, 0]
        for t in range(lc.off[ent, 1]):
            cand[lc.pool[o + t]] = 1.0
    best = -np.inf
    for a in range(n_act):
        if cand[a] == 0.0:
            continue
        g = 0.0
        for j in range(n):
            for c in range(s1.shape[0]):
                s1[c] = states[j, c]
            disc = 1.0
            for d in range(d0, dmax):
                scenario_stream(rng, seed, ids[j], d)
                _o, r, done = step(s1, a, s2, rng)
                cnt[C_STEPS] += 1
                g += disc * r
                if done:
                    break
                same = True
                for c in range(s1.shape[0]):
                    if s2[c] != s1[c]:
                        same = False
                        break
                if same:
                    rest = dmax - d - 1
                    if gamma >= 1.0:
                        g += r * rest
                    else:
                        g += disc * gamma * r * (1.0 - gamma**rest) / (1.0 - gamma)
                    break
                for c in range(s1.shape[0]):
                    s1[c] = s2[c]
                disc *= gamma
        best = max(best, g / n)
    return best


@njit
def _node_bounds(step, legal, b, tree, lc, tab, ab, fp, ip, seed, scr, rng):  # pragma: no cover
    """Set the new node ``b``'s bounds from its scenarios (``scr``: scratch arrays)."""
    bi, bf, pid, pst, cnt = tree.bi, tree.bf, tree.pid, tree.pst, tree.cnt
    ss, s1, s2, live, _cand, acand = scr
    off, n, d = bi[b, B_OFF], bi[b, B_N], bi[b, B_DEPTH]
    dmax = ip[I_DEPTH]
    left = dmax - d
    mode = ip[I_LOWER]
    use_table = tab.mc[0] > 0
    u = 0.0
    for j in range(n):
        u += _upper(tab, ab, pst[off + j], left, fp)
    u /= n
    low = -np.inf
    ids = pid[off : off + n]
    if left <= 0:
        low = 0.0
    else:
        if use_table and mode & LOWER_TABLE:
            for j in range(n):
                for c in range(pst.shape[1]):
                    ss[j, c] = pst[off + j, c]
            low = _table_policy_value(step, ids, ss, n, d, seed, tab, fp, ip, live, s1, rng, cnt)
        if mode & LOWER_REPEAT:
            rep = _repeat_value(step, legal, ids, pst[off : off + n], n, d, seed, fp, ip, lc,
                                s1, s2, acand, rng, cnt)  # fmt: skip
            low = max(low, rep)
        if mode & LOWER_ROLLOUT or (not use_table and mode & LOWER_TABLE):
            g = 0.0
            for j in range(n):
                for c in range(pst.shape[1]):
                    s1[c] = pst[off + j, c]
                g += _rollout_value(step, legal, s1, s2, pid[off + j], seed, d, dmax, ip[I_NACT],
                                    ip[I_TRIES], fp[F_GAMMA], lc, rng, cnt)  # fmt: skip
            low = max(low, g / n)
    if u < low:
        u = low
    w = n / ip[I_K] * fp[F_GAMMA] ** d
    bf[b, B_U] = u
    bf[b, B_L0] = w * low
    bf[b, B_L] = w * low
    bf[b, B_MU] = max(w * low, w * u - fp[F_LAMBDA])


# ---- tree operations --------------------------------------------------------------------------
@njit(inline="always")
def _excess(b, bi, bf, k, xi):  # pragma: no cover - compiled
    """Weighted excess uncertainty of node ``b``."""
    gap_root = bf[0, B_MU] - bf[0, B_L]
    return bf[b, B_MU] - bf[b, B_L] - bi[b, B_N] / k * xi * gap_root


@njit(inline="always")
def _make_default(b, bf):  # pragma: no cover - compiled
    bf[b, B_MU] = bf[b, B_L0]
    bf[b, B_L] = bf[b, B_L0]


@njit
def _refresh(b, tree, gamma):  # pragma: no cover - compiled
    """Re-derive node ``b``'s bounds (and its action nodes') from its children."""
    bi, bf, ai, af = tree.bi, tree.bf, tree.ai, tree.af
    max_u = -np.inf
    max_mu = -np.inf
    max_l = -np.inf
    for x in range(bi[b, B_FIRST], bi[b, B_FIRST] + bi[b, B_NA]):
        wu = 0.0
        smu = 0.0
        sl = 0.0
        for c in range(ai[x, A_FIRST], ai[x, A_FIRST] + ai[x, A_NC]):
            wu += bi[c, B_N] * bf[c, B_U]
            smu += bf[c, B_MU]
            sl += bf[c, B_L]
        af[x, A_MU] = af[x, A_RHO] + smu
        af[x, A_L] = af[x, A_RHO] + sl
        max_u = max(max_u, (af[x, A_RSUM] + gamma * wu) / bi[b, B_N])
        max_mu = max(max_mu, af[x, A_MU])
        max_l = max(max_l, af[x, A_L])
    bf[b, B_U] = max_u
    bf[b, B_MU] = max(bf[b, B_L0], max_mu)
    bf[b, B_L] = max(bf[b, B_L0], max_l)


@njit
def _backup(b, tree, gamma):  # pragma: no cover - compiled
    """Re-derive the bounds of every ancestor of ``b``."""
    while b != 0:
        b = tree.ai[tree.bi[b, B_PARENT], A_NODE]
        _refresh(b, tree, gamma)


@njit
def _prune(b, tree, fp, k, gamma):  # pragma: no cover - compiled
    """The regularisation's blocking (as ARDESPOT): a node is made a default leaf when an
    ancestor ``b'`` at ``m`` steps above it has ``(|scen(b')| / K) gamma^depth U(b') - l0(b')
    <= lambda m``: expanding below it cannot pay for the policy size. Returns whether it did."""
    bi, bf, ai = tree.bi, tree.bf, tree.ai
    lam = fp[F_LAMBDA]
    x = b
    blocked = False
    while x != 0:
        found = False
        m = 1
        y = ai[bi[x, B_PARENT], A_NODE]
        while y != 0:
            lhs = bi[y, B_N] / k * gamma ** bi[y, B_DEPTH] * bf[y, B_U] - bf[y, B_L0]
            if lhs <= lam * m:
                found = True
                break
            y = ai[bi[y, B_PARENT], A_NODE]
            m += 1
        if not found:
            break
        _make_default(x, bf)
        _backup(x, tree, gamma)
        blocked = True
        x = ai[bi[x, B_PARENT], A_NODE]
    return blocked


@njit
def _expand(
    step, legal, b, tree, lc, tab, ab, fp, ip, seed, scr, obs_buf, grp, rng
):  # pragma: no cover
    """Give ``b`` an action node for every action legal in one of its scenarios, and each
    action node a child per observation its scenarios produce. False (nothing changed) when
    the tree or the pool cannot hold the worst case."""
    bi, bf, ai, af, pid, pst, cnt = tree
    n_act = ip[I_NACT]
    k = ip[I_K]
    gamma = fp[F_GAMMA]
    off, n, d = bi[b, B_OFF], bi[b, B_N], bi[b, B_DEPTH]
    cand = scr[4]  # the candidate set (1.0 = candidate)
    for a in range(n_act):
        cand[a] = 0.0
    n_cand = 0
    for j in range(n):
        ent = legal_entry(legal, pst[off + j], n_act, lc)
        o = lc.off[ent, 0]
        for t in range(lc.off[ent, 1]):
            a = lc.pool[o + t]
            if cand[a] == 0.0:
                cand[a] = 1.0
                n_cand += 1
    if (
        cnt[C_ANODES] + n_cand > ai.shape[0]
        or cnt[C_NODES] + n_cand * n > bi.shape[0]
        or cnt[C_POOL] + n_cand * n + n > pid.shape[0]
    ):
        cnt[C_FULL] += 1
        return False
    bi[b, B_FIRST] = cnt[C_ANODES]
    bi[b, B_NA] = n_cand
    nxt = scr[1]
    w = gamma**d / k
    for a in range(n_act):
        if cand[a] == 0.0:
            continue
        x = cnt[C_ANODES]
        cnt[C_ANODES] = x + 1
        rsum = 0.0
        n_obs = 0
        p0 = cnt[C_POOL]
        # step every scenario; survivors go to the pool in observation groups
        for j in range(n):
            scenario_stream(rng, seed, pid[off + j], d)
            obs, r, done = step(pst[off + j], a, nxt, rng)
            cnt[C_STEPS] += 1
            rsum += r
            if done:
                grp[j] = -1
                continue
            g = 0
            while g < n_obs and obs_buf[g] != obs:
                g += 1
            if g == n_obs:
                obs_buf[g] = obs
                n_obs += 1
            grp[j] = g
            for c in range(pst.shape[1]):
                pst[p0 + j, c] = nxt[c]  # staged after the pool's end, regrouped below
        first_child = cnt[C_NODES]
        q = p0 + n  # staging rows are p0 .. p0 + n; children's blocks start after them
        total = 0
        for g in range(n_obs):
            child = first_child + g
            m = 0
            for j in range(n):
                if grp[j] == g:
                    pid[q + total + m] = pid[off + j]
                    for c in range(pst.shape[1]):
                        pst[q + total + m, c] = pst[p0 + j, c]
                    m += 1
            bi[child, B_PARENT] = x
            bi[child, B_DEPTH] = d + 1
            bi[child, B_OFF] = p0 + total
            bi[child, B_N] = m
            bi[child, B_FIRST] = -1
            bi[child, B_NA] = 0
            bi[child, B_OBS] = obs_buf[g]
            total += m
        # move the grouped blocks down over the staging rows
        for t in range(total):
            pid[p0 + t] = pid[q + t]
            for c in range(pst.shape[1]):
                pst[p0 + t, c] = pst[q + t, c]
        cnt[C_POOL] = p0 + total
        cnt[C_NODES] = first_child + n_obs
        ai[x, A_NODE] = b
        ai[x, A_ACT] = a
        ai[x, A_FIRST] = first_child
        ai[x, A_NC] = n_obs
        ai[x, A_VISITS] = 0
        af[x, A_RSUM] = rsum
        af[x, A_RHO] = w * rsum - fp[F_LAMBDA]
        smu = 0.0
        sl = 0.0
        for g in range(n_obs):
            _node_bounds(step, legal, first_child + g, tree, lc, tab, ab, fp, ip, seed, scr, rng)
            smu += bf[first_child + g, B_MU]
            sl += bf[first_child + g, B_L]
        af[x, A_MU] = af[x, A_RHO] + smu
        af[x, A_L] = af[x, A_RHO] + sl
        if d + 1 > cnt[C_DEPTH]:
            cnt[C_DEPTH] = d + 1
    return True


@njit(inline="always")
def _next_best(b, tree, k, xi):  # pragma: no cover - compiled
    """The child of ``b``'s largest-mu action with the largest excess uncertainty (-1: the
    action has no child, every scenario ended)."""
    bi, bf, ai, af = tree.bi, tree.bf, tree.ai, tree.af
    best = -np.inf
    bx = bi[b, B_FIRST]
    for x in range(bi[b, B_FIRST], bi[b, B_FIRST] + bi[b, B_NA]):
        if af[x, A_MU] > best:
            best = af[x, A_MU]
            bx = x
    ai[bx, A_VISITS] += 1
    best = -np.inf
    bc = -1
    for c in range(ai[bx, A_FIRST], ai[bx, A_FIRST] + ai[bx, A_NC]):
        e = _excess(c, bi, bf, k, xi)
        if e > best:
            best = e
            bc = c
    return bc


# ---- the search ---------------------------------------------------------------------------------
SEARCH_SIG = types.int64(
    STEP_FT, LEGAL_FT, I64_2D, types.uint64, types.int64, DESPOT_TREE_T, LEGAL_CACHE_T,
    MDP_TABLE_T, ABSTRACT_TABLE_T, F64_1D, I64_1D,
)  # fmt: skip


@kernel(SEARCH_SIG, nogil=True)
def search(step, legal, roots, seed, n_trials, tree, lc, tab, ab, fp, ip):  # pragma: no cover
    """Run up to ``n_trials`` trials; returns the number run (fewer when the root's gap
    ``mu - l`` fell to ``fp[F_EPS]``: the search is done). A fresh tree (``cnt[C_NODES]``
    = 0) gets its root from the scenarios ``roots`` (K states, scenario i = row i) and is
    expanded at once, so every legal root action has bounds. Releases the GIL."""
    bi, bf, ai, af, pid, pst, cnt = tree
    k = ip[I_K]
    size = roots.shape[1]
    n_act = ip[I_NACT]
    dmax = ip[I_DEPTH]
    gamma = fp[F_GAMMA]
    xi = fp[F_XI]
    rng = np.zeros(1, np.uint64)
    scr = (
        np.empty((k, size), np.int64),
        np.empty(size, np.int64),
        np.empty(size, np.int64),
        np.empty(k, np.int64),
        np.empty(n_act, np.float64),
        np.empty(n_act, np.float64),
    )
    obs_buf = np.empty(k, np.int64)
    grp = np.empty(k, np.int64)
    if cnt[C_NODES] == 0:
        for j in range(k):
            pid[j] = j
            for c in range(size):
                pst[j, c] = roots[j, c]
        cnt[C_POOL] = k
        cnt[C_NODES] = 1
        bi[0, B_PARENT] = -1
        bi[0, B_DEPTH] = 0
        bi[0, B_OFF] = 0
        bi[0, B_N] = k
        bi[0, B_FIRST] = -1
        bi[0, B_NA] = 0
        bi[0, B_OBS] = -1
        _node_bounds(step, legal, 0, tree, lc, tab, ab, fp, ip, seed, scr, rng)
        if dmax > 0 and _expand(
            step, legal, 0, tree, lc, tab, ab, fp, ip, seed, scr, obs_buf, grp, rng
        ):
            if bi[0, B_NA] > 0:
                _refresh(0, tree, gamma)
    done = 0
    while done < n_trials:
        if bf[0, B_MU] - bf[0, B_L] <= fp[F_EPS] or bi[0, B_NA] == 0:
            break
        b = 0
        while bi[b, B_DEPTH] < dmax and _excess(b, bi, bf, k, xi) > 0.0:
            if b != 0 and _prune(b, tree, fp, k, gamma):
                break
            if bi[b, B_FIRST] == -1:
                if not _expand(
                    step, legal, b, tree, lc, tab, ab, fp, ip, seed, scr, obs_buf, grp, rng
                ):
                    _make_default(b, bf)
                    break
                if bi[b, B_NA] == 0:  # nothing legal in any scenario: worth its default
                    _make_default(b, bf)
                    break
            c = _next_best(b, tree, k, xi)
            if c < 0:  # the best action ends every scenario: b's bounds are its actions'
                _refresh(b, tree, gamma)
                break
            b = c
        if bi[b, B_DEPTH] >= dmax:
            _make_default(b, bf)
        _backup(b, tree, gamma)
        cnt[C_TRIALS] += 1
        done += 1
    return done


@njit(cache=True)
def root_actions(tree, q, mu, n):  # pragma: no cover - compiled
    """Per root action: the regularised lower bound ``l`` (the value the choice maximises),
    the upper bound ``mu`` and the trials through it."""
    bi, ai, af = tree.bi, tree.ai, tree.af
    for x in range(bi[0, B_FIRST], bi[0, B_FIRST] + bi[0, B_NA]):
        a = ai[x, A_ACT]
        q[a] = af[x, A_L]
        mu[a] = af[x, A_MU]
        n[a] = ai[x, A_VISITS]
