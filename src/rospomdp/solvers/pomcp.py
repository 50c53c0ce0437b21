"""POMCP (Silver & Veness 2010) over the flat-array kernel in ``pomcp_kernel``.

The Python side only allocates the tree, slices the time budget into batches of simulations
(numba cannot read the clock; each batch is sized to ~10 ms so the per-call overhead stays
below 1%) and turns the root's statistics into a decision.
"""

from __future__ import annotations

import logging
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from rospomdp.compile.rng import seed_stream
from rospomdp.errors import did_you_mean
from rospomdp.solvers import pomcp_kernel as K
from rospomdp.solvers.base import (
    CANDIDATES,
    MDP_LEAVES,
    ROLLOUTS,
    UCB_MODES,
    Budget,
    CompiledLike,
    PlanInfo,
    PlanningError,
    SolverConfig,
    SolverConfigError,
    posterior_sample,
    register_planner,
)
from rospomdp.solvers.bounds import auto_legal_tries
from rospomdp.solvers.mdp_heuristic import MDPHeuristic
from rospomdp.solvers.risk import RootRisk
from rospomdp.solvers.tables import NO_TABLE
from rospomdp.solvers.tables import legal_cache as legal_cache_arrays

log = logging.getLogger(__name__)

_BATCH_SECONDS = 0.01
_FIRST_BATCH = 64


def _pow2_at_least(n: int) -> int:
    return 1 << max(4, int(n - 1).bit_length())


class Tree:
    """One search tree (``pomcp_kernel.TreeArrays``) and its legal-action cache
    (``tables.LegalCache``), allocated for the kernel."""

    def __init__(self, n_actions: int, max_nodes: int, max_edges: int, legal_cache: int):
        words = (n_actions + 63) // 64
        self.arrays = K.TreeArrays(
            np.empty((max_nodes, K.N_ND), np.int64),
            np.zeros((max_nodes, words), np.uint64),
            np.empty((max_edges, K.N_ED), np.int64),
            np.empty(max_edges, np.float64),
            np.empty(max_edges, np.float64),
            np.empty((_pow2_at_least(2 * max_nodes), 3), np.int64),
            np.zeros(K.N_CNT, np.int64),
        )
        self.nd, self.nmask, self.ed, self.eq, self.pq, self.ht, self.cnt = self.arrays
        self.nmap = np.empty(max_nodes, np.int64)
        self.emap = np.empty(max_edges, np.int64)
        self.lc = legal_cache_arrays(n_actions, legal_cache)  # survives tree resets
        self.reset()

    def reset(self) -> None:
        self.cnt[:] = 0
        self.cnt[K.C_ROOT] = -1
        self.ht[:, K.HT_EDGE] = -1

    @property
    def root(self) -> int:
        return int(self.cnt[K.C_ROOT])

    @property
    def n_nodes(self) -> int:
        return int(self.cnt[K.C_NODES])

    @property
    def n_edges(self) -> int:
        return int(self.cnt[K.C_EDGES])


@dataclass
class _Worker:
    """A root-parallel worker's tree, float / int kernel slots and random stream."""

    tree: Tree
    fp: np.ndarray
    ip: np.ndarray
    rng: np.ndarray


class POMCP:
    """POMCP planner (``make_planner("pomcp", compiled, config)``; settings in
    ``config.pomcp``).

    Each simulation draws a start state uniformly from the belief's particles, descends the
    tree by UCB1 over the node's candidate actions (``candidates``; default the union of
    actions legal in any state that reached the node, so hidden-state illegality is priced),
    expands one node, values it by a rollout (``rollout``) and backs up discounted returns. Depth (tree + rollout) is ``config.max_depth`` or the model's horizon, or the
    ``depth`` given to ``plan`` (e.g. the steps left in the episode).
    """

    def __init__(self, compiled: CompiledLike, config: SolverConfig | None = None):
        self.compiled = compiled
        self.config = config = config or SolverConfig()
        self.n_actions = int(compiled.n_actions)
        self.action_names = tuple(compiled.action_names)
        if self.n_actions < 1:
            raise SolverConfigError(f"model {getattr(compiled, 'name', '?')!r} has no actions")
        self.fallback_action: int | None = None
        if config.fallback != "raise":
            if config.fallback not in self.action_names:
                hint = did_you_mean(config.fallback, self.action_names)
                raise SolverConfigError(
                    f"solver config: fallback={config.fallback!r}; expected 'raise' or the name "
                    "of a ground action of the model" + (f" ({hint})" if hint else "")
                )
            self.fallback_action = self.action_names.index(config.fallback)
        self.depth = int(config.max_depth or compiled.horizon)
        max_edges = config.pomcp.max_edges or 4 * config.pomcp.max_nodes
        self.tree = Tree(self.n_actions, config.pomcp.max_nodes, max_edges, config.legal_cache)
        self.fp = np.zeros(K.N_FP, np.float64)
        self.ip = np.zeros(K.N_IP, np.int64)
        self.fp[K.F_C] = -1.0 if config.pomcp.ucb_c is None else config.pomcp.ucb_c
        self.fp[K.F_GAMMA] = float(compiled.discount)
        self.ip[K.I_ROLLOUT] = ROLLOUTS[config.pomcp.rollout]
        self.ip[K.I_NACT] = self.n_actions
        tries = config.legal_tries
        self.ip[K.I_TRIES] = auto_legal_tries(compiled) if tries is None else tries
        self.ip[K.I_CAND] = CANDIDATES[config.pomcp.candidates]
        self.ip[K.I_CMODE] = UCB_MODES[config.pomcp.ucb_c_mode]
        self.ip[K.I_NOOP] = config.pomcp.rollout_noop_redraws
        self.ip[K.I_PSTATES] = config.pomcp.prior_states
        self._set_priors(config.pomcp.rollout == "mdp")  # again per plan, once the table is known
        self.rng = seed_stream(config.seed)
        self._reused = False
        self.mdp: MDPHeuristic | None = None
        if config.pomcp.rollout == "mdp":
            self.mdp = MDPHeuristic(
                int(compiled.state_size),
                self.depth,
                config.mdp_max_states,
                config.mdp_samples,
                config.mdp_max_states * 128,
            )
            self.ip[K.I_LEAF] = MDP_LEAVES[config.pomcp.mdp_leaf]
        # root-parallel workers beyond the first: their own tree, counters and stream
        self._extra = [
            _Worker(
                Tree(self.n_actions, config.pomcp.max_nodes, max_edges, config.legal_cache),
                self.fp.copy(),
                self.ip.copy(),
                seed_stream(config.seed, w),
            )
            for w in range(1, config.threads)
        ]
        self._pool = ThreadPoolExecutor(config.threads) if config.threads > 1 else None
        self.reset()

    def _set_priors(self, table: bool) -> None:
        """Prior visits and c scale for the kernel, auto values resolved (``PomcpConfig``)."""
        n0, scale = self.config.pomcp.priors_and_scale(table)
        self.ip[K.I_PRIOR] = n0
        self.fp[K.F_CSCALE] = scale

    # ---- Planner protocol --------------------------------------------------------------
    def reset(self) -> None:
        """New episode: empty tree, fresh random stream, forgotten reward range."""
        self.rng = seed_stream(self.config.seed)
        for w in self._workers():
            w.tree.reset()
            w.fp[K.F_RMIN] = np.inf
            w.fp[K.F_RMAX] = -np.inf
            w.fp[K.F_GN] = w.fp[K.F_GMEAN] = w.fp[K.F_GM2] = 0.0
        for i, w in enumerate(self._extra, 1):
            w.rng[:] = seed_stream(self.config.seed, i)
        self._reused = False

    def _workers(self) -> list[_Worker]:
        """Worker 0 (this planner's own ``tree``/``fp``/``ip``/``rng``) and the others."""
        return [_Worker(self.tree, self.fp, self.ip, self.rng), *self._extra]

    def plan(
        self,
        belief: Any,
        budget: Budget | int | float | None = None,
        depth: int | None = None,
    ) -> tuple[int, PlanInfo]:
        """Search from ``belief`` (a ``ParticleBelief`` or an int64 [n, state_size] array)."""
        clock = time.thread_time if self.config.budget_clock == "cpu" else time.perf_counter
        t_top = clock()
        bud = Budget.of(budget, self.config)
        particles = np.ascontiguousarray(getattr(belief, "particles", belief), dtype=np.int64)
        if particles.ndim != 2 or particles.shape[1] != self.compiled.state_size:
            raise SolverConfigError(
                f"plan: belief particles have shape {particles.shape}; expected "
                f"(n, {self.compiled.state_size})"
            )
        if particles.shape[0] == 0:
            raise PlanningError("plan: the belief has no particles")
        risk = RootRisk(self.compiled, particles, self.config.max_invalid_risk)
        particles = self._root_sample(belief, particles)
        t_top = clock() - t_top  # the top-up counts against the time budget
        t = self.tree
        if self.mdp is not None and self.ip[K.I_LEAF] >= 1:
            gamma = float(self.compiled.discount)
            if self.mdp.extend(self.compiled, particles, gamma, self.config.seed, t.lc) < 0:
                self.ip[K.I_LEAF] = 0
                log.warning(
                    "pomcp: more than %d reachable states; the mdp leaf value is off, "
                    "random-legal rollouts instead",
                    self.config.mdp_max_states,
                )
        table = NO_TABLE
        self.fp[K.F_VSPREAD] = 0.0
        if self.mdp is not None and self.ip[K.I_LEAF] >= 1:
            table = self.mdp.table
            self.fp[K.F_VSPREAD] = self.mdp.spread()
        self._set_priors(table is not NO_TABLE)
        self.ip[K.I_MAXDEPTH] = max(1, int(depth if depth is not None else self.depth))
        self.ip[K.I_MERGE] = 1
        workers = self._workers()
        for w in workers:
            w.ip[:] = self.ip
            for slot in (K.F_C, K.F_CSCALE, K.F_GAMMA, K.F_VSPREAD):
                w.fp[slot] = self.fp[slot]
            w.tree.cnt[K.C_SIMS] = 0
            w.tree.cnt[K.C_DEPTH] = 0
            w.tree.cnt[K.C_FULL] = 0
        n_w = len(workers)
        shares = [None if bud.sims is None else bud.sims // n_w + (i < bud.sims % n_w)
                  for i in range(n_w)]  # fmt: skip
        # the mdp table is built once per model region and is not charged (as before)
        if self._pool is None:
            wall = self._search(workers[0], particles, table, shares[0], bud.seconds, clock, t_top)
        else:
            jobs = [
                self._pool.submit(self._search, w, particles, table, n, bud.seconds, clock, t_top)
                for w, n in zip(workers, shares, strict=True)
                if n is None or n > 0
            ]
            wall = max(j.result() for j in jobs)
        if any(w.tree.cnt[K.C_FULL] for w in workers):
            log.debug("pomcp: tree full (%d refused expansions)", int(t.cnt[K.C_FULL]))
        q, nvis = self._root_values(workers)
        q[nvis == 0] = np.nan
        fallback = False
        if nvis.max() > 0:
            action = risk.choose(np.where(nvis > 0, q, -np.inf), "pomcp")
        elif self.fallback_action is not None:
            action, fallback = self.fallback_action, True
            log.warning(
                "pomcp: no action simulated at the root; falling back to %s",
                self.action_names[action],
            )
        else:
            raise PlanningError(
                "pomcp: no action was simulated at the root (no particle has a legal action, "
                "or the budget was too small); set fallback to a safe action name to continue"
            )
        c = float(K.current_c(self.fp, int(self.ip[K.I_CMODE])))
        info = PlanInfo(
            action=action,
            action_name=self.action_names[action],
            simulations=sum(int(w.tree.cnt[K.C_SIMS]) for w in workers),
            max_depth=max(int(w.tree.cnt[K.C_DEPTH]) for w in workers),
            wall_time=wall,
            q=q,
            n=nvis,
            tree_nodes=sum(w.tree.n_nodes for w in workers),
            tree_edges=sum(w.tree.n_edges for w in workers),
            reused=self._reused,
            fallback=fallback,
            ucb_c=float(c),
            invalid_risk=risk.of(action),
            risk_fallback=risk.fallback,
            action_names=self.action_names,
        )
        return action, info

    def _search(
        self,
        w: _Worker,
        particles: np.ndarray,
        table: Any,
        sims: int | None,
        seconds: float | None,
        clock: Any,
        t_top: float,
    ) -> float:
        """One worker's searches until its share of the budget is spent; returns the time
        taken (the root top-up ``t_top`` included)."""
        step, legal = self.compiled.step, self.compiled.legal
        t0 = clock() - t_top
        done = 0
        batch = _FIRST_BATCH
        while True:
            n = batch if sims is None else min(batch, sims - done)
            done += K.search(step, legal, particles, n, w.tree.arrays, w.tree.lc, table, w.fp,
                             w.ip, w.rng)  # fmt: skip
            elapsed = clock() - t0  # includes the root top-up
            if sims is not None and done >= sims:
                break
            if seconds is not None:
                left = seconds - elapsed
                if left <= 0:
                    break
                rate = done / max(elapsed, 1e-9)
                batch = int(min(max(rate * min(_BATCH_SECONDS, left), 16), 1 << 22))
            else:
                batch = min(batch * 4, 1 << 16)
        return clock() - t0

    def _root_values(self, workers: list[_Worker]) -> tuple[np.ndarray, np.ndarray]:
        """Per action: the root's mean return over every worker's tree (visit-weighted) and
        the visits (NaN / 0 where no tree tried the action)."""
        qsum = np.zeros(self.n_actions)
        nvis = np.zeros(self.n_actions, np.int64)
        if len(workers) == 1:  # one tree: its values as they are
            q = np.full(self.n_actions, np.nan)
            if workers[0].tree.root >= 0:
                t = workers[0].tree
                K.root_stats(t.nd, t.ed, t.eq, t.root, q, nvis)
            q[nvis == 0] = np.nan
            return q, nvis
        for w in workers:
            if w.tree.root < 0:
                continue
            q = np.full(self.n_actions, np.nan)
            n = np.zeros(self.n_actions, np.int64)
            K.root_stats(w.tree.nd, w.tree.ed, w.tree.eq, w.tree.root, q, n)
            qsum += np.where(n > 0, q * n, 0.0)
            nvis += n
        with np.errstate(invalid="ignore", divide="ignore"):
            q = qsum / nvis
        q[nvis == 0] = np.nan
        return q, nvis

    def _root_sample(self, belief: Any, particles: np.ndarray) -> np.ndarray:
        """The belief's particles topped up to ``root_particles`` (``posterior_sample``)."""
        return posterior_sample(
            self.compiled, belief, particles, self.config.pomcp.root_particles,
            self.config.root_replay_tries, self.rng,
        )  # fmt: skip

    def update(self, action: int, obs: int) -> bool:
        """Re-root at the (action, obs) child if ``reuse_tree`` and it exists, else reset."""
        kept = []
        for w in self._workers():
            t = w.tree
            child = -1
            if self.config.pomcp.reuse_tree and t.root >= 0:
                child = int(K.find_child(t.nd, t.ed, t.ht, t.root, int(action), int(obs)))
            if child < 0:
                t.reset()
            else:
                K.reroot(child, t.nd, t.nmask, t.ed, t.eq, t.pq, t.ht, t.cnt, t.nmap, t.emap)
            kept.append(child >= 0)
        self._reused = kept[0]
        return kept[0]

    def root_children(self) -> dict[int, tuple[int, float]]:
        """{action: (visits, Q)} at the current root (for tests and logs)."""
        t = self.tree
        if t.root < 0:
            return {}
        q = np.full(self.n_actions, np.nan)
        n = np.zeros(self.n_actions, np.int64)
        K.root_stats(t.nd, t.ed, t.eq, t.root, q, n)
        return {a: (int(n[a]), float(q[a])) for a in range(self.n_actions) if not np.isnan(q[a])}

    def search_tree(self, top: int, depth: int) -> dict[str, Any] | None:
        """The last search's top branches (``tree_export``; worker 0's tree)."""
        from rospomdp.solvers import tree_export as X

        names, obs = self.action_names, X.obs_namer(self.compiled)
        return X.pomcp_tree(self.tree.arrays, names, top, depth, obs, 1 + len(self._extra))


register_planner("pomcp", POMCP)
