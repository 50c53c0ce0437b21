"""Differential testing of a compiled model against the reference interpreter.

Reachable states come from random walks of legal actions (interpreter, seeded). For each
checked (state, action) pair both simulators draw ``n`` transitions; two-sample chi-square
tests (scipy ``chi2_contingency``) compare the joint outcome (next state, observation id,
reward, done) and each component's marginal. Categories seen fewer than 10 times in total are
pooled. The caller applies one family-wise threshold (Bonferroni) to every p-value collected.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2_contingency

from rospomdp.compile import CompiledModel
from rospomdp.compile.rng import seed_stream
from rospomdp.model import interpreter as interp
from rospomdp.model.pomdp import Model


def reachable_states(model: Model, n_walks: int, depth: int, seed: int) -> list[np.ndarray]:
    """Distinct states visited by random legal walks from sampled initial states."""
    rng = np.random.default_rng(seed)
    acts = model.grounding.actions
    seen: dict[bytes, np.ndarray] = {}
    for _ in range(n_walks):
        s = interp.sample_initial_state(model, rng)
        for _ in range(depth):
            arr = interp.state_to_array(model, s)
            seen.setdefault(arr.tobytes(), arr)
            legal = [a for a in acts if interp.is_legal(model, s, a)]
            if not legal:
                break
            a = legal[int(rng.integers(len(legal)))]
            s, _, _, done = interp.step(model, s, a, rng)
            if done:
                seen.setdefault(
                    interp.state_to_array(model, s).tobytes(), interp.state_to_array(model, s)
                )
                break
    return list(seen.values())


def two_sample_p(a: Sequence[Hashable], b: Sequence[Hashable]) -> float | None:
    """p-value that two samples share one distribution (None: a single category)."""
    ca, cb = Counter(a), Counter(b)
    cats = sorted(set(ca) | set(cb), key=repr)
    rows: list[list[int]] = [[], []]
    pool = [0, 0]
    for k in cats:
        if ca[k] + cb[k] < 10:
            pool[0] += ca[k]
            pool[1] += cb[k]
        else:
            rows[0].append(ca[k])
            rows[1].append(cb[k])
    if pool[0] + pool[1] > 0:
        rows[0].append(pool[0])
        rows[1].append(pool[1])
    if len(rows[0]) < 2:
        return None
    return float(chi2_contingency(np.array(rows), correction=False)[1])


@dataclass
class PairReport:
    state: np.ndarray
    action: int
    pvalues: dict[str, float] = field(default_factory=dict)


def sample_compiled(cm: CompiledModel, s: np.ndarray, a: int, n: int, seed: int) -> list[tuple]:
    rng = seed_stream(seed)
    out = cm.new_state()
    res = []
    for _ in range(n):
        oid, r, done = cm.step(s, a, out, rng)
        res.append((out.tobytes(), int(oid), round(float(r), 9), bool(done)))
    return res


def sample_interp(cm: CompiledModel, s: np.ndarray, a: int, n: int, seed: int) -> list[tuple]:
    m = cm.model
    rng = np.random.default_rng(seed)
    sd = interp.array_to_state(m, s)
    ga = m.grounding.actions[a]
    res = []
    for _ in range(n):
        nxt, obs, r, done = interp.step(m, sd, ga, rng)
        res.append(
            (
                interp.state_to_array(m, nxt).tobytes(),
                cm.obs_from_tuple(a, obs),
                round(float(r), 9),
                bool(done),
            )
        )
    return res


def compare_pair(cm: CompiledModel, s: np.ndarray, a: int, n: int, seed: int) -> PairReport:
    """Chi-square p-values for one (state, action): joint outcome and every marginal."""
    xs = sample_compiled(cm, s, a, n, seed)
    ys = sample_interp(cm, s, a, n, seed + 1)
    rep = PairReport(s, a)
    p = two_sample_p(xs, ys)
    if p is not None:
        rep.pvalues["joint"] = p
    for j, name in ((1, "obs"), (2, "reward"), (3, "done")):
        p = two_sample_p([x[j] for x in xs], [y[j] for y in ys])
        if p is not None:
            rep.pvalues[name] = p
    sx = np.array([np.frombuffer(x[0], dtype=np.int64) for x in xs])
    sy = np.array([np.frombuffer(y[0], dtype=np.int64) for y in ys])
    for i in range(sx.shape[1]):
        p = two_sample_p(sx[:, i].tolist(), sy[:, i].tolist())
        if p is not None:
            rep.pvalues[f"s[{i}]"] = p
    # outcomes one simulator can produce and the other never did (with enough mass)
    cx, cy = Counter(xs), Counter(ys)
    for k in set(cx) | set(cy):
        if (cx[k] == 0 and cy[k] >= 25) or (cy[k] == 0 and cx[k] >= 25):
            rep.pvalues[f"support:{k[1:]}"] = 0.0
    return rep


def compare_init(cm: CompiledModel, n: int, seed: int) -> float | None:
    rng = seed_stream(seed)
    out = cm.new_state()
    xs = []
    for _ in range(n):
        cm.init(out, rng)
        xs.append(out.tobytes())
    g = np.random.default_rng(seed + 1)
    ys = [
        interp.state_to_array(cm.model, interp.sample_initial_state(cm.model, g)).tobytes()
        for _ in range(n)
    ]
    return two_sample_p(xs, ys)


def check_legal(cm: CompiledModel, states: list[np.ndarray]) -> list[tuple[int, int]]:
    """(state index, action) pairs where compiled legal() and the interpreter disagree."""
    m = cm.model
    bad = []
    for i, s in enumerate(states):
        sd = interp.array_to_state(m, s)
        for a, ga in enumerate(m.grounding.actions):
            if bool(cm.legal(s, a)) != interp.is_legal(m, sd, ga):
                bad.append((i, a))
    return bad


def differential(
    cm: CompiledModel,
    states: list[np.ndarray],
    pairs_per_state: int,
    n: int,
    seed: int,
    alpha: float = 1e-3,
) -> tuple[list[str], int]:
    """Run ``compare_pair`` on legal and illegal pairs; returns (failures, number of tests).

    A failure is a p-value below ``alpha / number_of_tests`` (Bonferroni)."""
    rng = np.random.default_rng(seed)
    reports = []
    for k, s in enumerate(states):
        legal = [a for a in range(cm.n_actions) if cm.legal(s, a)]
        illegal = [a for a in range(cm.n_actions) if not cm.legal(s, a)]
        chosen = list(rng.permutation(legal)[:pairs_per_state]) if legal else []
        if illegal and k % 3 == 0:
            chosen.append(int(rng.choice(illegal)))
        for a in chosen:
            reports.append(compare_pair(cm, s, int(a), n, seed + 7919 * len(reports)))
    n_tests = sum(len(r.pvalues) for r in reports)
    thr = alpha / max(n_tests, 1)
    fails = [
        f"{cm.action_names[r.action]} @ {r.state.tolist()}: {name} p={p:.2e}"
        for r in reports
        for name, p in r.pvalues.items()
        if p < thr
    ]
    return fails, n_tests
