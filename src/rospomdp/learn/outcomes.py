"""Every outcome of one step, exactly: the reference interpreter with each draw enumerated.

``Outcomes(model, params).of(state, action)`` lists ``(next state, observation, reward, done,
counts, log p)`` for each joint value of the step's random draws: ``counts`` says how often
each parameter category was drawn (so the outcome's probability is
``exp(log p) * prod theta[c] ** counts[c]``), ``log p`` collects the draws of fixed
probabilities. The interpreter's memo keeps one draw per fluent instance, as in sampling.
Enumeration replays the step with a script of branch choices (depth first), so the semantics
are the interpreter's own. Continuous draws (Normal, Uniform) cannot be enumerated.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rospomdp.errors import RospomdpError
from rospomdp.learn.params import ParamSet
from rospomdp.model.expr import Bernoulli, Const, Discrete, Expr, If, Normal, Uniform, to_text
from rospomdp.model.interpreter import _Step, array_to_state, is_legal, state_to_array
from rospomdp.model.pomdp import INVALID, GroundAction, Model


class LearnError(RospomdpError):
    """The model or the logs cannot be learned from (what and where is in the message)."""


#: (next state tuple, observation tuple or INVALID, reward, done, {component: count}, log p)
Outcome = tuple[tuple[int, ...], Any, float, bool, dict[int, int], float]


class _Enumerating(_Step):
    """One replay of a step: draws follow ``script`` (then the first branch) and are recorded."""

    def __init__(
        self,
        model: Model,
        state: dict,
        action: GroundAction,
        script: list[int],
        ps: ParamSet,
        offsets: list[int],
        theta: list[tuple[float, ...]],
    ):
        super().__init__(model, state, action, np.random.default_rng(0))
        self.script = script
        self.ps = ps
        self.offsets = offsets
        self.theta = theta
        self.branches: list[int] = []
        self.counts: dict[int, int] = {}
        self.logp = 0.0

    def _choose(self, options: list[tuple[Any, float, int | None]]) -> Any:
        """``options``: (value, probability, component or None for a fixed probability)."""
        options = [o for o in options if o[2] is not None or o[1] > 0.0]
        i = len(self.branches)
        k = self.script[i] if i < len(self.script) else 0
        self.branches.append(len(options))
        value, p, comp = options[k]
        if comp is None:
            self.logp += math.log(p)
        else:
            self.counts[comp] = self.counts.get(comp, 0) + 1
        return value

    def _leaf(self, e: Expr, env: dict[str, int]) -> tuple[float, Const | None]:
        if isinstance(e, Const):
            return float(e.value), e
        if isinstance(e, If):
            return self._leaf(e.then if self.eval(e.cond, env) else e.else_, env)
        return float(self.eval(e, env)), None

    def eval(self, e: Expr, env: dict[str, int]) -> Any:
        if isinstance(e, Bernoulli):
            p, leaf = self._leaf(e.p, env)
            pid = self.ps.bernoulli.get(id(leaf), -1) if leaf is not None else -1
            if pid < 0:
                return self._choose([(True, p, None), (False, 1.0 - p, None)])
            o = self.offsets[pid]
            return self._choose([(True, p, o), (False, 1.0 - p, o + 1)])
        if isinstance(e, Discrete):
            values = [self.eval(v, env) for v, _ in e.outcomes]
            pid, cats = self.ps.discrete.get(id(e), (-1, ()))
            if pid < 0:
                probs = [float(self.eval(p, env)) for _, p in e.outcomes]
                return self._choose([(v, p, None) for v, p in zip(values, probs, strict=True)])
            o = self.offsets[pid]
            return self._choose([(v, 0.0, o + c) for v, c in zip(values, cats, strict=True)])
        if isinstance(e, Normal | Uniform):
            raise LearnError(
                f"{to_text(e)}: a continuous draw cannot be enumerated; models with Normal or "
                "Uniform draws cannot be learned from logs"
            )
        return super().eval(e, env)


class Outcomes:
    """Memoised exact outcome lists per (state, ground action)."""

    def __init__(self, model: Model, ps: ParamSet, max_outcomes: int = 100_000):
        self.model = model
        self.ps = ps
        self.offsets = ps.offsets
        self.theta = [p.values for p in ps.params]
        self.max_outcomes = max_outcomes
        self.actions = list(model.grounding.actions)
        self.memo: dict[tuple[tuple[int, ...], int], list[Outcome]] = {}

    def of(self, state: tuple[int, ...], a: int) -> list[Outcome]:
        key = (state, a)
        hit = self.memo.get(key)
        if hit is None:
            hit = self.memo[key] = self._enumerate(state, a)
        return hit

    def _enumerate(self, state_t: tuple[int, ...], a: int) -> list[Outcome]:
        m = self.model
        ga = self.actions[a]
        state = array_to_state(m, np.asarray(state_t, dtype=np.int64))
        if not is_legal(m, state, ga):
            return [(state_t, INVALID, float(m.invalid_penalty), False, {}, 0.0)]
        g = m.grounding
        out: list[Outcome] = []
        script: list[int] = []
        while True:
            ctx = _Enumerating(m, state, ga, script, self.ps, self.offsets, self.theta)
            nxt = {key: ctx.fluent(key[0], key[1], True) for key in g.state.keys}
            obs = tuple(ctx.fluent(key[0], key[1], True) for key in g.observ.keys)
            reward = float(ctx.eval(m.reward, {}))
            after = _Step(m, nxt, ga, np.random.default_rng(0))
            done = False
            if m.goal is not None and after.eval(m.goal.condition, {}):
                reward += m.goal.reward
                done = True
            if m.terminal is not None and after.eval(m.terminal, {}):
                done = True
            nt = tuple(int(x) for x in state_to_array(m, nxt))
            out.append((nt, obs, reward, done, ctx.counts, ctx.logp))
            if len(out) > self.max_outcomes:
                raise LearnError(
                    f"{ga.name}: more than {self.max_outcomes} joint draw outcomes in one step; "
                    "too many for exact smoothing"
                )
            br = ctx.branches
            choices = script + [0] * (len(br) - len(script))
            j = len(br) - 1
            while j >= 0 and choices[j] >= br[j] - 1:
                j -= 1
            if j < 0:
                return out
            script = choices[:j] + [choices[j] + 1]
