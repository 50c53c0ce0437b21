"""AR-DESPOT (Ye, Somani, Hsu & Lee, JAIR 2017) over the kernel in ``despot_kernel``.

Each decision samples K scenarios (a root state drawn uniformly from the belief's particles and
a random stream), builds a sparse belief tree over them by anytime trials guided by upper and
lower bounds derived from the model (``bounds``), and plays the root action with the best
regularised lower bound. The tree is rebuilt at every decision (no reuse), as in the paper.

A "simulation" of the budget is one trial (a descent from the root, expanding one node: K or
fewer steps per action there, plus the new nodes' bound rollouts); ``PlanInfo.simulations``
counts trials, ``PlanInfo.q`` holds each root action's regularised lower bound (the value
the choice maximises) and ``PlanInfo.n`` the trials through it. With ``threads`` > 1 each worker builds its own tree over its own scenarios
(root-parallel, releasing the GIL) and the root actions' lower bounds are averaged.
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
from rospomdp.solvers import despot_kernel as D
from rospomdp.solvers.base import (
    DESPOT_LOWER,
    DESPOT_LOWER_NO_TABLE,
    Budget,
    CompiledLike,
    PlanInfo,
    PlanningError,
    SolverConfig,
    SolverConfigError,
    posterior_sample,
    register_planner,
)
from rospomdp.solvers.bounds import ModelBounds, auto_legal_tries
from rospomdp.solvers.risk import RootRisk
from rospomdp.solvers.tables import NO_TABLE, AbstractTable, LegalCache, MDPTable, legal_cache

log = logging.getLogger(__name__)

_BATCH_SECONDS = 0.01
_FIRST_BATCH = 4


@dataclass
class _Worker:
    tree: D.DespotTree
    lc: LegalCache
    fp: np.ndarray
    ip: np.ndarray


class DESPOT:
    """AR-DESPOT planner (``make_planner("despot", compiled, config)``; settings in
    ``config.despot``)."""

    def __init__(self, compiled: CompiledLike, config: SolverConfig | None = None):
        self.compiled = compiled
        self.config = config = config or SolverConfig()
        dc = config.despot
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
        if dc.depth is not None:
            self.depth = min(self.depth, dc.depth)
        self.bounds = ModelBounds(
            compiled, self.depth, config.mdp_max_states, config.mdp_samples, config.seed,
            dc.abstraction_states,
        )  # fmt: skip
        size = int(compiled.state_size)
        rows = max(4 * dc.scenarios, (dc.pool_mb << 20) // (8 * (size + 1)))
        tries = auto_legal_tries(compiled) if config.legal_tries is None else config.legal_tries
        self.workers = []
        for _ in range(config.threads):
            tree = D.DespotTree(
                np.empty((dc.max_nodes, D.N_BI), np.int64),
                np.empty((dc.max_nodes, D.N_BF), np.float64),
                np.empty((dc.max_nodes, D.N_AI), np.int64),
                np.empty((dc.max_nodes, D.N_AF), np.float64),
                np.empty(rows, np.int64),
                np.empty((rows, size), np.int64),
                np.zeros(D.N_CNT, np.int64),
            )
            ip = np.zeros(D.N_IP, np.int64)
            ip[D.I_NACT] = self.n_actions
            ip[D.I_K] = dc.scenarios
            ip[D.I_TRIES] = tries
            fp = np.zeros(D.N_FP, np.float64)
            fp[D.F_GAMMA] = float(compiled.discount)
            fp[D.F_LAMBDA] = dc.lam
            fp[D.F_XI] = dc.xi
            fp[D.F_EPS] = dc.gap
            lc = legal_cache(self.n_actions, config.legal_cache)
            self.workers.append(_Worker(tree, lc, fp, ip))
        self._pool = ThreadPoolExecutor(config.threads) if config.threads > 1 else None
        self._decision = 0
        self._replay_rng = seed_stream(config.seed, 0x5CE)

    # ---- Planner protocol --------------------------------------------------------------
    def reset(self) -> None:
        """New episode: the scenario streams start over (the table is kept: it is the
        model's, not the episode's)."""
        self._decision = 0

    def update(self, action: int, obs: int) -> bool:
        """DESPOT rebuilds its tree at every decision: nothing is kept."""
        return False

    def plan(
        self, belief: Any, budget: Budget | int | float | None = None, depth: int | None = None
    ) -> tuple[int, PlanInfo]:
        """Search from ``belief`` (a ``ParticleBelief`` or an int64 [n, state_size] array)."""
        clock = time.thread_time if self.config.budget_clock == "cpu" else time.perf_counter
        t_start = clock()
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
        dc = self.config.despot
        if dc.exact_scenarios:
            particles = posterior_sample(
                self.compiled, belief, particles, dc.scenarios, self.config.root_replay_tries,
                self._replay_rng,
            )  # fmt: skip
        self.bounds.clock = clock
        table = self.bounds.prepare(particles, self.workers[0].lc)
        ab = self.bounds.abstract
        lower = DESPOT_LOWER[dc.lower]
        if lower < 0:
            lower = D.LOWER_TABLE if table is not NO_TABLE else DESPOT_LOWER_NO_TABLE
        d = self.depth if depth is None else max(1, min(self.depth, int(depth)))
        n_w = len(self.workers)
        shares = [
            None if bud.sims is None else bud.sims // n_w + (i < bud.sims % n_w) for i in range(n_w)
        ]
        jobs = []
        for i, w in enumerate(self.workers):
            w.ip[D.I_DEPTH] = d
            w.ip[D.I_LOWER] = lower
            w.fp[D.F_RMAX] = self.bounds.rmax if np.isfinite(self.bounds.rmax) else 0.0
            w.fp[D.F_INVALID] = self.bounds.invalid_penalty
            w.tree.cnt[:] = 0
            ss = np.random.SeedSequence([self.config.seed & (2**63 - 1), self._decision, i])
            pick = np.random.default_rng(ss).integers(0, len(particles), dc.scenarios)
            roots = np.ascontiguousarray(particles[pick])
            seed = ss.generate_state(1, np.uint64)[0]
            jobs.append((w, roots, seed, table, ab, shares[i]))
        self._decision += 1
        # the table and the scenarios count against the budget; the abstraction, built once
        # per model, does not (like the compiled model)
        t_prep = clock() - t_start - self.bounds.build_seconds
        if self._pool is None:
            wall = self._search(*jobs[0], bud.seconds, clock, t_prep)
        else:
            futs = [self._pool.submit(self._search, *j, bud.seconds, clock, t_prep) for j in jobs]
            wall = max(f.result() for f in futs)
        return self._decide(wall, risk)

    # ---- internals ---------------------------------------------------------------------
    def _search(
        self,
        w: _Worker,
        roots: np.ndarray,
        seed: np.uint64,
        table: MDPTable,
        ab: AbstractTable,
        trials: int | None,
        seconds: float | None,
        clock: Any,
        t_prep: float,
    ) -> float:
        """One worker's trials until its share of the budget is spent or the root's gap is
        closed; returns the time taken (preparation included)."""
        c = self.compiled
        t0 = clock() - t_prep
        done = 0
        batch = _FIRST_BATCH
        while True:
            n = batch if trials is None else max(0, min(batch, trials - done))
            ran = D.search(c.step, c.legal, roots, seed, n, w.tree, w.lc, table, ab, w.fp, w.ip)
            done += ran
            elapsed = clock() - t0
            if ran < n or (trials is not None and done >= trials):
                break
            if seconds is not None:
                left = seconds - elapsed
                if left <= 0:
                    break
                rate = done / max(elapsed, 1e-9)
                batch = int(min(max(rate * min(_BATCH_SECONDS, left), 1), 1 << 20))
            else:
                batch = min(batch * 4, 1 << 12)
        return clock() - t0

    def _decide(self, wall: float, risk: RootRisk) -> tuple[int, PlanInfo]:
        """The root action with the best lower bound, averaged over the workers' trees."""
        lsum = np.zeros(self.n_actions)
        have = np.zeros(self.n_actions, np.int64)
        nvis = np.zeros(self.n_actions, np.int64)
        for w in self.workers:
            q = np.full(self.n_actions, np.nan)
            mu = np.full(self.n_actions, np.nan)
            n = np.zeros(self.n_actions, np.int64)
            if w.tree.cnt[D.C_NODES] > 0 and w.tree.bi[0, D.B_NA] > 0:
                D.root_actions(w.tree, q, mu, n)
            ok = ~np.isnan(q)
            lsum[ok] += q[ok]
            have += ok
            nvis += n
        q = np.where(have > 0, lsum / np.maximum(have, 1), np.nan)
        fallback = False
        if (have > 0).any():
            action = risk.choose(np.where(have > 0, q, -np.inf), "despot")
        elif self.fallback_action is not None:
            action, fallback = self.fallback_action, True
            log.warning(
                "despot: no root action has a bound; falling back to %s",
                self.action_names[action],
            )
        else:
            raise PlanningError(
                "despot: no root action is legal in any scenario (or the tree is too small to "
                "expand the root); set fallback to a safe action name to continue"
            )
        cnts = [w.tree.cnt for w in self.workers]
        info = PlanInfo(
            action=action,
            action_name=self.action_names[action],
            simulations=sum(int(c[D.C_TRIALS]) for c in cnts),
            max_depth=max(int(c[D.C_DEPTH]) for c in cnts),
            wall_time=wall,
            q=q,
            n=nvis,
            tree_nodes=sum(int(c[D.C_NODES]) for c in cnts),
            tree_edges=sum(int(c[D.C_ANODES]) for c in cnts),
            reused=False,
            fallback=fallback,
            ucb_c=0.0,
            invalid_risk=risk.of(action),
            risk_fallback=risk.fallback,
            action_names=self.action_names,
        )
        if any(c[D.C_FULL] for c in cnts):
            log.debug("despot: tree full (%d refused expansions)", int(cnts[0][D.C_FULL]))
        return action, info

    def root_bounds(self) -> tuple[float, float]:
        """(lower, upper) bound of the root's value after the last plan (worker 0; the
        regularised bounds l and mu)."""
        bf = self.workers[0].tree.bf
        return float(bf[0, D.B_L]), float(bf[0, D.B_MU])

    def search_tree(self, top: int, depth: int) -> dict[str, Any] | None:
        """The last search's top branches (``tree_export``; worker 0's tree)."""
        from rospomdp.solvers import tree_export as X

        names, obs = self.action_names, X.obs_namer(self.compiled)
        return X.despot_tree(self.workers[0].tree, names, top, depth, obs, len(self.workers))


register_planner("despot", DESPOT)
