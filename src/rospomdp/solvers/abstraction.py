"""An admissible upper bound from additive abstractions of the model (pattern databases).

Used where the fully observable MDP table does not fit (RockSample(15,15): 7.4 M states).
Built from the model's own expressions, no domain code:

1. The reward of every ground action is split into additive terms ``r = sum_t r_t``
   (top-level sums, ``sum_{?x}`` aggregates expanded per object, ``if c then a + b else d``
   distributed when ``c`` is deterministic). Each term reads a few state slots.
2. A *pattern* is a set of state slots closed under the model's dependencies: every slot's
   next value (its CPF, through primed reads and interm fluents) reads only slots of the
   pattern, and it holds every slot read by the preconditions, the termination condition and
   the goal. A term's pattern is the closure of the slots it reads.
3. Terms are packed into *components* (unions of term patterns, at most ``max_states``
   abstract states each); the invalid-action penalty and the goal reward go to the first
   component. Each component is an MDP over its pattern's values: transitions from the
   compiled ``step`` on a state whose pattern slots hold the abstract state (the closure
   makes the outcome independent of the other slots), reward the sum of its terms, values
   by finite-horizon value iteration (``tables.abstract_values``).

Why ``U(s, h) = sum_c V_c(pattern_c(s), h)`` bounds the true value ``V*(s, h)``: for any
policy pi of the full model (it may see the whole state and history), its return is the sum
over components of the discounted rewards of each component's terms (plus the penalty /
goal shares, which go to one component). Under pi, the pattern values of component c follow
the component's transition law whatever the other slots are (closure), and the rewards of its
terms are functions of those values and the action, so pi restricted to component c is a
(history-dependent, randomised) policy of the component MDP, whose return is at most the
component's optimum V_c. Hence V^pi(s) <= sum_c V_c, and taking the best pi, V*(s) <= U(s).
Maximising each component separately is what makes U an upper bound and not the value.

Several decompositions (other packings of the same terms) give several upper bounds; the
smallest is still an upper bound, so they combine by **min** (a cost heuristic would take
the max of lower bounds; rewards flip it). Transitions are estimated from ``samples`` draws
per (abstract state, action), as the MDP table's are: exact for deterministic dynamics.

The same term tables bound the one-step reward: ``Rmax`` = the best over actions of the
largest sum of its terms (maximised jointly over the slots several terms share, separately
over each term's own), plus the goal reward, and at least the invalid penalty.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rospomdp.model.expr import (
    DISTRIBUTIONS,
    Action,
    Agg,
    Const,
    Expr,
    Fluent,
    If,
    Op,
    is_stochastic,
)
from rospomdp.model.ground import value_count
from rospomdp.model.interpreter import _Step
from rospomdp.model.simplify import partial_eval
from rospomdp.solvers.tables import (
    NO_ABSTRACTION,
    AbstractTable,
    abstract_table,
    abstract_transitions,
    abstract_values,
)

log = logging.getLogger(__name__)

#: most values a term's own slots may take to be tabulated
TERM_MAX_STATES = 1 << 16
#: most shared-slot assignments enumerated for the joint maximum of a action's terms (Rmax)
RMAX_MAX_SHARED = 1 << 16


class Unsupported(Exception):
    """The model has a construct the abstraction does not handle (then no abstraction)."""


@dataclass
class Term:
    action: int
    expr: Expr
    slots: tuple[int, ...]
    table: np.ndarray | None = None  # value per assignment of ``slots`` (last slot fastest)


@dataclass
class Abstraction:
    """What ``build`` found: the packed table (or ``NO_ABSTRACTION``), the proven one-step
    reward bound (None: not proven), the components' sizes and why it failed if it did."""

    table: AbstractTable
    rmax: float | None
    sizes: list[list[int]]
    reason: str = ""


class _Analysis:
    """The model's reward terms and slot dependencies (see the module docstring)."""

    def __init__(self, compiled: Any):
        model = getattr(compiled, "model", None)
        if model is None:
            raise Unsupported("the compiled model carries no model expressions")
        self.m = model
        self.g = model.grounding
        self.keys = self.g.state.keys
        self.index = self.g.state.index
        self.radix: list[int] = []
        self.low: list[int] = []
        for k in self.keys:
            f = model.fluents[k[0]]
            n = value_count(model, f)
            self.radix.append(0 if n is None else int(n))
            self.low.append(int(f.bounds[0]) if f.range == "int" and f.bounds else 0)
        self.actions = tuple(compiled.ground_actions)
        if len(self.actions) != int(compiled.n_actions):
            raise Unsupported("ground actions and compiled actions differ")
        self._cur: dict[tuple[str, tuple[int, ...]], frozenset[int]] = {}

    # ---- reads ---------------------------------------------------------------------------
    def _fluent_slots(self, x: Fluent) -> list[int]:
        if all(isinstance(a, Const) for a in x.args):
            key = (x.name, tuple(int(a.value) for a in x.args))  # type: ignore[attr-defined]
            return [self.index[key]] if key in self.index else []
        return [i for i, k in enumerate(self.keys) if k[0] == x.name]

    def reads(self, e: Expr, *, allow_next: bool) -> tuple[set[int], set[Any]]:
        """(state slots read now, next-step dependencies: primed state keys and interm keys);
        with ``allow_next`` False those must be empty (a reward term)."""
        now: set[int] = set()
        nxt: set[Any] = set()
        for x in e.walk():
            if isinstance(x, DISTRIBUTIONS) and not allow_next:
                raise Unsupported("a stochastic reward term")
            if not isinstance(x, Fluent):
                continue
            f = self.m.fluents.get(x.name)
            if f is None or f.kind == "nonfluent":
                continue
            if f.kind == "state" and not x.primed:
                now.update(self._fluent_slots(x))
                continue
            if not allow_next:
                raise Unsupported(f"a reward term reads {x.name}{chr(39) if x.primed else ''}")
            if f.kind == "state":
                nxt.update(("s", i) for i in self._fluent_slots(x))
            elif f.kind == "interm":
                if all(isinstance(a, Const) for a in x.args):
                    nxt.add(("i", x.name, tuple(int(a.value) for a in x.args)))  # type: ignore[attr-defined]
                else:
                    for args in self.m.ground_args(f.params):
                        nxt.add(("i", x.name, tuple(args)))
            else:
                raise Unsupported(f"a dependency on {f.kind} fluent {x.name}")
        return now, nxt

    def _cpf_reads(self, name: str, args: tuple[int, ...], stack: frozenset) -> frozenset[int]:
        """The current slots the next value of fluent ``name(args)`` depends on."""
        key = (name, args)
        if key in self._cur:
            return self._cur[key]
        if key in stack:
            raise Unsupported(f"cyclic dependency through {name}")
        f = self.m.fluents[name]
        if f.cpf is None:
            out = frozenset([self.index[key]]) if key in self.index else frozenset()
        else:
            e = partial_eval(f.cpf.expr, self.m, dict(zip(f.cpf.vars, args, strict=True)))
            now, nxt = self.reads(e, allow_next=True)
            acc = set(now)
            for d in nxt:
                if d[0] == "s":
                    k2 = self.keys[d[1]]
                    acc |= self._cpf_reads(k2[0], k2[1], stack | {key})
                else:
                    acc |= self._cpf_reads(d[1], d[2], stack | {key})
            out = frozenset(acc)
        self._cur[key] = out
        return out

    def closure(self, slots: set[int]) -> frozenset[int]:
        todo = list(slots)
        out = set(slots)
        while todo:
            k = self.keys[todo.pop()]
            for j in self._cpf_reads(k[0], k[1], frozenset()):
                if j not in out:
                    out.add(j)
                    todo.append(j)
        return frozenset(out)

    def size(self, slots: Any) -> float:
        return math.prod(float(self.radix[i]) for i in slots)

    # ---- reward terms --------------------------------------------------------------------
    def split(self, e: Expr) -> list[Expr]:
        """Additive terms of ``e`` (their sum equals ``e`` in every state)."""
        if isinstance(e, Const):
            return [] if e.value == 0 else [e]
        if isinstance(e, Op) and e.op == "+":
            return [t for a in e.args for t in self.split(a)]
        if isinstance(e, Op) and e.op == "-" and len(e.args) == 2:
            return self.split(e.args[0]) + [Op("*", (Const(-1), t)) for t in self.split(e.args[1])]
        if isinstance(e, If) and not is_stochastic(e.cond):
            zero = Const(0)
            out: list[Expr] = [If(e.cond, t, zero) for t in self.split(e.then)]
            return out + [If(e.cond, zero, t) for t in self.split(e.else_)]
        if isinstance(e, Op) and e.op == "*" and len(e.args) == 2:
            for i in (0, 1):
                parts = self.split(e.args[1 - i])
                if len(parts) > 1:
                    return [Op("*", (e.args[i], t)) for t in parts]
        if isinstance(e, Agg) and e.op == "sum":
            acc: list[Expr] = []
            types = [t for _, t in e.vars]
            for combo in itertools.product(*(range(len(self.m.objects(t))) for t in types)):
                b = {v: i for (v, _), i in zip(e.vars, combo, strict=True)}
                acc += self.split(partial_eval(e.body, self.m, b))
            return acc
        return [e]

    def terms(self) -> list[Term]:
        out = []
        for a, ga in enumerate(self.actions):
            r = partial_eval(self.m.reward, self.m, {}, (ga.schema, ga.args))
            for t in self.split(r):
                t = partial_eval(t, self.m, {}, (ga.schema, ga.args))
                if isinstance(t, Const) and t.value == 0:
                    continue
                if any(isinstance(x, Action) for x in t.walk()):
                    raise Unsupported("an action fluent left in a reward term")
                now, _ = self.reads(t, allow_next=False)
                out.append(Term(a, t, tuple(sorted(now))))
        return out

    def tabulate(self, t: Term) -> np.ndarray:
        """The term's value for every assignment of its slots (the interpreter's evaluator)."""
        if self.size(t.slots) > TERM_MAX_STATES or any(self.radix[i] == 0 for i in t.slots):
            raise Unsupported("a reward term reads too many state values")
        ga = self.actions[t.action]
        rng = np.random.default_rng(0)
        vals = []
        ranges = [range(self.low[i], self.low[i] + self.radix[i]) for i in t.slots]
        for combo in itertools.product(*ranges):
            st = {self.keys[i]: v for i, v in zip(t.slots, combo, strict=True)}
            vals.append(float(_Step(self.m, st, ga, rng).eval(t.expr, {})))
        return np.array(vals, np.float64)

    def condition_table(self, e: Expr | None) -> tuple[tuple[int, ...], np.ndarray] | None:
        """A deterministic condition on the (next) state tabulated over the slots it reads."""
        if e is None:
            return None
        now, _ = self.reads(e, allow_next=False)
        slots = tuple(sorted(now))
        if self.size(slots) > TERM_MAX_STATES:
            raise Unsupported("the goal condition reads too many state values")
        rng = np.random.default_rng(0)
        vals = []
        ranges = [range(self.low[i], self.low[i] + self.radix[i]) for i in slots]
        for combo in itertools.product(*ranges):
            st = {self.keys[i]: v for i, v in zip(slots, combo, strict=True)}
            vals.append(float(bool(_Step(self.m, st, None, rng).eval(e, {}))))
        return slots, np.array(vals, np.float64)

    def base(self) -> frozenset[int]:
        """Slots every pattern holds: those read by preconditions, termination and goal."""
        acc: set[int] = set()
        for ga in self.actions:
            a = self.m.actions[ga.schema]
            b = {v: i for (v, _), i in zip(a.params, ga.args, strict=True)}
            now, _ = self.reads(partial_eval(a.precondition, self.m, b), allow_next=True)
            acc |= now
        for e in (self.m.terminal, self.m.goal.condition if self.m.goal else None):
            if e is not None:
                now, _ = self.reads(e, allow_next=False)
                acc |= now
        return self.closure(acc)


def _index_in(slots: tuple[int, ...], sub: tuple[int, ...], radix: list[int]) -> np.ndarray:
    """For every abstract state of ``slots`` (last fastest), the index of its restriction to
    ``sub`` (a subset, last fastest)."""
    shape = [radix[i] for i in slots]
    grids = np.indices(shape).reshape(len(slots), -1) if slots else np.zeros((0, 1), np.int64)
    idx = np.zeros(grids.shape[1], np.int64)
    for i in sub:
        j = slots.index(i)
        idx = idx * radix[i] + grids[j]
    return idx


def _rmax(an: _Analysis, terms: list[Term], goal_reward: float, penalty: float) -> float:
    """A proven bound of the one-step reward (module docstring)."""
    best = -np.inf
    for a in range(len(an.actions)):
        # terms of the same slots are one term (if c then x else y is split in two)
        merged: dict[tuple[int, ...], Term] = {}
        for t in terms:
            if t.action != a:
                continue
            if t.slots in merged:
                m0 = merged[t.slots]
                assert m0.table is not None and t.table is not None
                merged[t.slots] = Term(a, m0.expr, t.slots, m0.table + t.table)
            else:
                merged[t.slots] = t
        ts = list(merged.values())
        count: dict[int, int] = {}
        for t in ts:
            for i in t.slots:
                count[i] = count.get(i, 0) + 1
        shared = tuple(sorted(i for i, c in count.items() if c > 1))
        if an.size(shared) <= RMAX_MAX_SHARED:
            tot = np.zeros(int(an.size(shared)))
            for t in ts:
                assert t.table is not None
                sub = tuple(i for i in t.slots if i in shared)
                m = np.full(int(an.size(sub)), -np.inf)
                np.maximum.at(m, _index_in(t.slots, sub, an.radix), t.table)
                tot += m[_index_in(shared, sub, an.radix)]
            val = float(tot.max()) if tot.size else 0.0
        else:
            val = float(sum(t.table.max() for t in ts if t.table is not None))
        best = max(best, val)
    return max(best + max(goal_reward, 0.0), penalty)


def _pack(atoms: list[frozenset[int]], an: _Analysis, max_states: int) -> list[frozenset[int]]:
    """Greedy packing of term patterns into components of at most ``max_states`` states:
    each atom joins the component it grows least, or starts one."""
    comps: list[frozenset[int]] = []
    for at in atoms:
        best, grow = -1, np.inf
        for i, c in enumerate(comps):
            u = c | at
            if an.size(u) <= max_states and an.size(u) / an.size(c) < grow:
                best, grow = i, an.size(u) / an.size(c)
        if best < 0:
            comps.append(at)
        else:
            comps[best] = comps[best] | at
    return comps


def build(
    compiled: Any,
    template: np.ndarray,
    depth: int,
    max_states: int,
    samples: int,
    seed: int,
    decompositions: int = 2,
) -> Abstraction:
    """The abstraction of ``compiled`` (module docstring); ``template`` is any state of the
    model (its non-pattern slots are never read). ``Abstraction.table`` is
    ``NO_ABSTRACTION`` when the model has a construct this does not handle or a pattern
    larger than ``max_states`` (``reason`` says which)."""
    try:
        an = _Analysis(compiled)
        terms = an.terms()
        for t in terms:
            t.table = an.tabulate(t)
        goal = an.m.goal
        g_reward = float(goal.reward) if goal is not None else 0.0
        penalty = float(compiled.invalid_penalty)
        rmax = _rmax(an, terms, g_reward, penalty)
    except (Unsupported, KeyError, ValueError, TypeError) as e:
        return Abstraction(NO_ABSTRACTION, None, [], f"no reward terms: {e}")
    try:
        base = an.base()
        goal_tab = an.condition_table(goal.condition) if goal is not None else None
        pats: dict[frozenset[int], list[Term]] = {}
        for t in terms:
            pats.setdefault(an.closure(set(t.slots)) | base, []).append(t)
        if not pats:
            pats[base] = []
        # a pattern inside another one adds nothing: its terms join the larger one
        atoms = sorted(pats, key=lambda p: (-len(p), sorted(p)))
        atoms = [p for p in atoms if not any(p < q for q in atoms)]
        if any(an.size(p) > max_states or any(an.radix[i] == 0 for i in p) for p in atoms):
            big = max(an.size(p) for p in atoms)
            return Abstraction(NO_ABSTRACTION, rmax, [], f"a pattern has {big:.0f} states")
    except (Unsupported, KeyError, ValueError, TypeError) as e:
        return Abstraction(NO_ABSTRACTION, rmax, [], f"dependencies: {e}")
    n_act = int(compiled.n_actions)
    gamma = float(compiled.discount)
    slots_l, low_l, mult_l, dec_l, vals, sizes = [], [], [], [], [], []
    orders = [atoms]
    rng = np.random.default_rng(seed)
    for _ in range(1, decompositions):
        orders.append([atoms[i] for i in rng.permutation(len(atoms))])
    seen: set[tuple[frozenset[int], ...]] = set()
    for order in orders:
        comps = _pack(order, an, max_states)
        if tuple(sorted(comps, key=sorted)) in seen:
            continue
        seen.add(tuple(sorted(comps, key=sorted)))
        d = len(seen) - 1
        dec_sizes = []
        for ci, comp in enumerate(comps):
            slots = tuple(sorted(comp))
            radix = np.array([an.radix[i] for i in slots], np.int64)
            low = np.array([an.low[i] for i in slots], np.int64)
            nz = int(np.prod(radix)) if len(slots) else 1
            mult = np.ones(len(slots), np.int64)
            for j in range(len(slots) - 2, -1, -1):
                mult[j] = mult[j + 1] * radix[j + 1]
            off = np.zeros(nz * n_act + 1, np.int64)
            cap = nz * n_act * 2
            while True:
                nzo = np.empty(cap, np.int64)
                flags = np.empty(cap, np.int64)
                tw = np.empty(cap, np.float64)
                cnt = np.zeros(1, np.int64)
                tpl = np.ascontiguousarray(template, dtype=np.int64).copy()
                got = abstract_transitions(
                    compiled.step, tpl, np.array(slots, np.int64), low, radix, n_act,
                    int(samples), int(seed) & 0x7FFFFFFFFFFFFFFF, off, nzo, flags, cnt, tw,
                )  # fmt: skip
                if got == -2:
                    return Abstraction(NO_ABSTRACTION, rmax, [], "a step left a slot's range")
                if got >= 0:
                    break
                cap *= 4
            rew = np.zeros((nz, n_act), np.float64)
            for p, ts in pats.items():
                if p <= comp and not any(p <= c for c in comps[:ci]):
                    for t in ts:
                        assert t.table is not None
                        rew[:, t.action] += t.table[_index_in(slots, t.slots, an.radix)]
            goal_v = np.zeros(nz, np.float64)
            pen = 0.0
            if ci == 0:
                pen = penalty
                if goal_tab is not None:
                    goal_v = g_reward * goal_tab[1][_index_in(slots, goal_tab[0], an.radix)]
            vt = np.zeros((nz, depth + 1), np.float64)
            abstract_values(off, nzo, flags, tw, rew, goal_v, pen, gamma, n_act, vt)
            slots_l.append(list(slots))
            low_l.append([int(x) for x in low])
            mult_l.append([int(x) for x in mult])
            dec_l.append(d)
            vals.append(vt)
            dec_sizes.append(nz)
        sizes.append(dec_sizes)
    return Abstraction(abstract_table(slots_l, low_l, mult_l, dec_l, vals), rmax, sizes)
