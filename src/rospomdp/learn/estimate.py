"""Estimating a model's probabilities from episode logs: EM over the hidden states.

The state is hidden, so what a log says about a parameter comes from the belief, not from the
observations taken as truth. For each episode the set of states the logged steps allow is
built exactly (``Outcomes``: every joint draw of each step; an outcome must give the logged
observation and, when the log has it, the logged reward), then EM alternates:

* E-step, per episode: scaled forward filtering ``α_{t+1}(s') ∝ Σ α_t(s) P(o_t, s' | s, a_t)``
  and backward smoothing ``β_t``; each outcome's posterior ``α_t(s) P(edge) β_{t+1}(s') / c_t``
  weights its draw counts, giving the expected number of times each category was drawn;
* M-step: ``θ = (α0 + E[n]) / Σ(α0 + E[n])``, the mean of the Dirichlet posterior, whose prior
  ``α0 = strength · θ_model`` is centred on the model's values (``--prior-strength``).

At the fixed point the report gives the posterior ``Dirichlet(α0 + E[n])``: its mean, a 95 %
credible interval and ``E[n]`` (the informative events). The interval counts the expected
draws as if they had been seen, so it is slightly narrow when the hidden state stays
ambiguous. When a step allows more than ``max_states`` hidden states, only the most probable
ones (filtered with the model's values) are kept, a beam of weighted particles; the report
says how many steps were cut and how much probability they dropped. A parameter no episode draws keeps its prior and is reported as unexercised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rospomdp.learn.logs import EpisodeData, Problem
from rospomdp.learn.outcomes import Outcomes
from rospomdp.learn.params import ParamSet
from rospomdp.model.interpreter import initial_worlds, state_to_array


@dataclass
class Trellis:
    """One episode's exact smoothing problem: initial weights and per-step outcome edges."""

    file: str
    init: np.ndarray
    #: per step: (source state index, next state index, log p of fixed draws, counts, n next)
    steps: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]] = field(
        default_factory=list
    )
    max_states: int = 0
    #: steps where the state set was cut to the ``max_states`` most probable states, and the
    #: filtering probability that was dropped in total (0 = exact smoothing)
    pruned_steps: int = 0
    pruned_mass: float = 0.0


def build_trellis(
    ep: EpisodeData,
    compiled: Any,
    outcomes: Outcomes,
    init: list[tuple[tuple[int, ...], float]],
    max_states: int,
) -> Trellis | Problem:
    """The episode's trellis, or the problem that makes it unusable (with its line)."""
    K = outcomes.ps.size
    support = [s for s, _ in init]
    tr = Trellis(ep.file, np.array([p for _, p in init], dtype=float))
    tr.init /= tr.init.sum()
    alpha = tr.init
    theta0 = current_values(outcomes.ps)
    log_theta0 = np.log(np.where(theta0 > 0, theta0, 1e-300))
    oid_cache: dict[tuple[tuple[int, ...], int], list[int]] = {}
    for t, st in enumerate(ep.steps):
        index: dict[tuple[int, ...], int] = {}
        src, dst, lf, rows = [], [], [], []
        for i, s in enumerate(support):
            outs = outcomes.of(s, st.action)
            key = (s, st.action)
            oids = oid_cache.get(key)
            if oids is None:
                oids = oid_cache[key] = [compiled.obs_from_tuple(st.action, o[1]) for o in outs]
            for (s_next, _obs, rew, _done, counts, logp), oid in zip(outs, oids, strict=True):
                if oid != st.obs_id:
                    continue
                if st.reward is not None and abs(rew - st.reward) > 1e-6 * max(1.0, abs(rew)):
                    continue
                j = index.setdefault(s_next, len(index))
                src.append(i)
                dst.append(j)
                lf.append(logp)
                row = np.zeros(K)
                for c, n in counts.items():
                    row[c] = n
                rows.append(row)
        if not src:
            r = "" if st.reward is None else f" with reward {st.reward:g}"
            return Problem(
                ep.file,
                st.line,
                f"step {t}: {compiled.action_names[st.action]} -> {st.symbol}{r} cannot happen "
                "in any state the earlier steps allow (hand-edited, or logged with a model of "
                "another structure?)",
            )
        S = np.array(src, dtype=np.int64)
        D = np.array(dst, dtype=np.int64)
        LF = np.array(lf)
        C = np.array(rows).reshape(len(src), K)
        states = list(index)
        tr.max_states = max(tr.max_states, len(states))
        w = alpha[S] * np.exp(LF + C @ log_theta0)
        nxt = np.bincount(D, w, minlength=len(states))
        if len(states) > max_states:  # keep the most probable states (under the prior values)
            keep = np.sort(np.argsort(-nxt, kind="stable")[:max_states])
            tr.pruned_mass += float(1.0 - nxt[keep].sum() / nxt.sum())
            tr.pruned_steps += 1
            new_id = np.full(len(states), -1)
            new_id[keep] = np.arange(len(keep))
            sel = new_id[D] >= 0
            S, D, LF, C = S[sel], new_id[D[sel]], LF[sel], C[sel]
            states = [states[i] for i in keep]
            nxt = nxt[keep]
        tr.steps.append((S, D, LF, C, len(states)))
        alpha = nxt / nxt.sum()
        support = states
    return tr


def current_values(ps: ParamSet) -> np.ndarray:
    """The model's values of every parameter category, concatenated."""
    return np.array([v for p in ps.params for v in p.values], dtype=float)


def initial_support(model: Any) -> list[tuple[tuple[int, ...], float]]:
    """The initial belief's states (as int tuples) and probabilities."""
    out: dict[tuple[int, ...], float] = {}
    for p, s in initial_worlds(model):
        k = tuple(int(x) for x in state_to_array(model, s))
        out[k] = out.get(k, 0.0) + p
    return list(out.items())


def smooth(tr: Trellis, log_theta: np.ndarray) -> tuple[np.ndarray, float]:
    """Expected draw counts of one episode under ``θ`` and its log-likelihood."""
    alpha = tr.init
    alphas, ws, cs = [], [], []
    for src, dst, lf, C, n in tr.steps:
        w = np.exp(lf + C @ log_theta)
        contrib = alpha[src] * w
        c = float(contrib.sum())
        alphas.append(alpha)
        ws.append(w)
        cs.append(c)
        alpha = np.bincount(dst, contrib, minlength=n) / c
    beta = np.ones(len(alpha))
    expected = np.zeros(log_theta.shape[0])
    for t in range(len(tr.steps) - 1, -1, -1):
        src, dst, _lf, C, _n = tr.steps[t]
        wb = ws[t] * beta[dst]
        xi = alphas[t][src] * wb / cs[t]
        expected += xi @ C
        beta = np.bincount(src, wb, minlength=len(alphas[t])) / cs[t]
    return expected, float(sum(math.log(c) for c in cs))


@dataclass
class Fit:
    """EM's fixed point: the posterior's Dirichlet parameters and the evidence per episode."""

    prior: np.ndarray
    expected: np.ndarray
    per_episode: np.ndarray  # (episodes, components) expected counts
    log_likelihood: float
    iterations: int
    converged: bool

    @property
    def posterior(self) -> np.ndarray:
        return self.prior + self.expected


def em(
    trellises: list[Trellis],
    ps: ParamSet,
    strength: float,
    max_iter: int = 500,
    tol: float = 1e-7,
) -> Fit:
    """Expectation-maximisation of the posterior mean (see the module docstring)."""
    offsets = ps.offsets
    theta0 = current_values(ps)
    prior = strength * theta0
    theta = theta0.copy()
    K = len(theta)
    per = np.zeros((len(trellises), K))
    ll = 0.0
    converged = False
    it = 0
    while it < max_iter:
        it += 1
        log_theta = np.log(np.where(theta > 0, theta, 1e-300))
        ll = 0.0
        for e, tr in enumerate(trellises):
            per[e], lle = smooth(tr, log_theta)
            ll += lle
        post = prior + per.sum(axis=0)
        new = theta.copy()
        for pid, p in enumerate(ps.params):
            sl = slice(offsets[pid], offsets[pid] + len(p.categories))
            tot = post[sl].sum()
            if tot > 0:
                new[sl] = post[sl] / tot
        delta = float(np.abs(new - theta).max()) if K else 0.0
        theta = new
        if delta < tol:
            converged = True
            break
    return Fit(prior, per.sum(axis=0), per, ll, it, converged)


def credible(alpha: np.ndarray, k: int, draws: int = 20000, seed: int = 0) -> tuple[float, float]:
    """95 % equal-tailed interval of category ``k`` under ``Dirichlet(alpha)`` (by sampling)."""
    pos = alpha > 0
    if pos.sum() <= 1 or alpha[k] <= 0:
        v = float(alpha[k] > 0)
        return v, v
    rng = np.random.default_rng(seed)
    x = rng.dirichlet(alpha[pos], draws)[:, int(np.flatnonzero(pos).tolist().index(k))]
    lo, hi = np.quantile(x, [0.025, 0.975])
    return float(lo), float(hi)
