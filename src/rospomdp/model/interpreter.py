"""The reference interpreter: the model's semantics as plain, slow, obvious Python.

It is the oracle every faster piece (the compiled simulator, pyRDDLGym round trips) is tested
against, so clarity beats speed. A state is a dict ``{(fluent, arg indices): value}`` over the
ground state fluents; ``state_to_array``/``array_to_state`` convert to the solvers' int64
vectors in ``model.grounding.state`` order.

Within one step every fluent instance is sampled at most once (memoised), so a CPF that reads
``success_pick`` twice sees one coin flip, as in RDDL.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from rospomdp.errors import ModelError
from rospomdp.model.expr import (
    Action,
    Agg,
    Bernoulli,
    Const,
    Discrete,
    Expr,
    Fluent,
    If,
    Normal,
    Obj,
    Op,
    Uniform,
    Var,
    by_node,
    to_text,
)
from rospomdp.model.pomdp import INVALID, GroundAction, GroundKey, Model, Value
from rospomdp.model.simplify import AGG_VALUE, apply_op

State = dict[GroundKey, Value]


def _as_value(f_range: str, v: Any) -> Value:
    if f_range == "bool":
        return bool(v)
    if f_range == "real":
        return float(v)
    return int(v)


class _Step:
    """Evaluation context of one transition: current state, action, lazily sampled s'."""

    def __init__(
        self,
        model: Model,
        state: Mapping[GroundKey, Value],
        action: GroundAction | None,
        rng: np.random.Generator,
    ):
        self.m = model
        self.s = state
        self.action = action
        self.rng = rng
        self.memo: dict[tuple[bool, GroundKey], Value] = {}  # (primed, key) -> value

    # -- fluent values ---------------------------------------------------------------------
    def fluent(self, name: str, args: tuple[int, ...], primed: bool) -> Value:
        f = self.m.fluents.get(name)
        if f is None:
            raise ModelError(f"undefined fluent '{name}'")
        key = (name, args)
        if f.kind == "nonfluent":
            return self.m.nonfluent_values.get(key, f.default)
        if f.kind == "state" and not primed:
            return self.s[key]
        memo_key = (f.kind == "state", key)
        if memo_key in self.memo:
            return self.memo[memo_key]
        if f.cpf is None:
            if f.kind != "state":
                raise ModelError(f"{f.kind} fluent '{name}' has no CPF", f.src)
            value: Value = self.s[key]  # no action changes it
        else:
            env = dict(zip(f.cpf.vars, args, strict=True))
            value = _as_value(f.range, self.eval(f.cpf.expr, env))
        self.memo[memo_key] = value
        return value

    # -- expressions: one handler per node type (``_EVAL``) ------------------------------------
    def eval(self, e: Expr, env: dict[str, int]) -> Any:
        return _EVAL[type(e)](self, e, env)

    def _args(self, e: Fluent | Action, env: dict[str, int]) -> tuple[int, ...]:
        return tuple(int(self.eval(a, env)) for a in e.args)

    def _fluent(self, e: Fluent, env: dict[str, int]) -> Any:
        return self.fluent(e.name, self._args(e, env), e.primed)

    def _action(self, e: Action, env: dict[str, int]) -> bool:
        if self.action is None or self.action.schema != e.name:
            return False
        return self._args(e, env) == self.action.args

    def _op(self, e: Op, env: dict[str, int]) -> Any:
        if e.op == "and":  # short-circuit, like the semantics of a guard
            return all(self.eval(a, env) for a in e.args)
        if e.op == "or":
            return any(self.eval(a, env) for a in e.args)
        if e.op == "=>":
            return (not self.eval(e.args[0], env)) or bool(self.eval(e.args[1], env))
        return apply_op(e.op, [self.eval(a, env) for a in e.args])

    def _if(self, e: If, env: dict[str, int]) -> Any:
        return self.eval(e.then if self.eval(e.cond, env) else e.else_, env)

    def _agg(self, e: Agg, env: dict[str, int]) -> Any:
        if e.op == "exists":
            bound = self._one_point(e, env)
            if bound is False:  # no binding can satisfy the body
                return False
            if isinstance(bound, dict):  # only the executed action's args can
                return bool(bound) and bool(self.eval(e.body, bound))
        values = []
        types = [t for _, t in e.vars]
        for combo in itertools.product(*(range(len(self.m.types[t].objects)) for t in types)):
            inner = dict(env)
            inner.update({v: i for (v, _), i in zip(e.vars, combo, strict=True)})
            values.append(self.eval(e.body, inner))
        return AGG_VALUE[e.op](values)

    def _bernoulli(self, e: Bernoulli, env: dict[str, int]) -> bool:
        p = float(self.eval(e.p, env))
        if not 0.0 <= p <= 1.0:
            raise ModelError(f"Bernoulli probability {p} outside [0, 1] in {to_text(e)}", e.src)
        return bool(self.rng.random() < p)

    def _discrete(self, e: Discrete, env: dict[str, int]) -> Any:
        values = [self.eval(v, env) for v, _ in e.outcomes]
        probs = [float(self.eval(p, env)) for _, p in e.outcomes]
        u = self.rng.random()
        acc = 0.0
        for v, p in zip(values, probs, strict=True):
            acc += p
            if u < acc:
                return v
        return values[-1]

    def _normal(self, e: Normal, env: dict[str, int]) -> float:
        return float(self.rng.normal(self.eval(e.mean, env), np.sqrt(self.eval(e.var, env))))

    def _uniform(self, e: Uniform, env: dict[str, int]) -> float:
        return float(self.rng.uniform(self.eval(e.low, env), self.eval(e.high, env)))

    def _one_point(self, e: Agg, env: dict[str, int]) -> dict[str, int] | bool | None:
        """For ``exists_{vars} [... ^ Action(S, vars) ^ ...]``: the only binding that can
        satisfy the body (the executed action's arguments), False if none can, None if the
        shortcut does not apply (then every binding is tried)."""
        body = e.body
        conj = body.args if isinstance(body, Op) and body.op == "and" else (body,)
        act = next((c for c in conj if isinstance(c, Action)), None)
        if act is None:
            return None
        if self.action is None or act.name != self.action.schema:
            return False
        names = {v for v, _ in e.vars}
        bound = {k: v for k, v in env.items() if k not in names}  # the quantifier shadows
        for arg, val in zip(act.args, self.action.args, strict=True):
            if isinstance(arg, Var) and arg.name in names:
                if bound.get(arg.name, val) != val:
                    return False
                bound[arg.name] = val
        return bound if names <= bound.keys() else None


_EVAL: dict[type[Expr], Callable[[_Step, Any, dict[str, int]], Any]] = by_node(
    "interpreter",
    {
        Const: lambda ctx, e, env: e.value,
        Var: lambda ctx, e, env: env[e.name],
        Obj: lambda ctx, e, env: ctx.m.types[e.type].index(e.name),
        Fluent: _Step._fluent,
        Action: _Step._action,
        Op: _Step._op,
        If: _Step._if,
        Agg: _Step._agg,
        Bernoulli: _Step._bernoulli,
        Discrete: _Step._discrete,
        Normal: _Step._normal,
        Uniform: _Step._uniform,
    },
)


def holds(
    model: Model, e: Expr, state: Mapping[GroundKey, Value], env: Mapping[str, int] | None = None
) -> bool:
    """Whether a deterministic condition holds in ``state`` (unprimed fluents read it)."""
    ctx = _Step(model, state, None, np.random.default_rng(0))
    return bool(ctx.eval(e, dict(env or {})))


def is_legal(model: Model, state: Mapping[GroundKey, Value], action: GroundAction) -> bool:
    """Whether ``action``'s precondition holds in ``state``."""
    a = model.actions[action.schema]
    env = {v: i for (v, _), i in zip(a.params, action.args, strict=True)}
    ctx = _Step(model, state, action, np.random.default_rng(0))
    return bool(ctx.eval(a.precondition, env))


def step(
    model: Model, state: Mapping[GroundKey, Value], action: GroundAction, rng: np.random.Generator
) -> tuple[State, tuple | str, float, bool]:
    """One transition: ``(next_state, observation, reward, done)``.

    ``observation`` is the tuple of observation-fluent values in ``grounding.observ`` order,
    or ``INVALID`` when the precondition is false (then the state stays and the reward is the
    model's invalid penalty).
    """
    if not is_legal(model, state, action):
        return dict(state), INVALID, float(model.invalid_penalty), False
    ctx = _Step(model, state, action, rng)
    g = model.grounding
    # interm fluents are sampled on demand by the CPFs that read them; state fluents in order
    nxt: State = {key: ctx.fluent(key[0], key[1], True) for key in g.state.keys}
    obs = tuple(ctx.fluent(key[0], key[1], True) for key in g.observ.keys)
    reward = float(ctx.eval(model.reward, {}))
    done = False
    after = _Step(model, nxt, action, rng)
    if model.goal is not None and after.eval(model.goal.condition, {}):
        reward += model.goal.reward
        done = True
    if model.terminal is not None and after.eval(model.terminal, {}):
        done = True
    return nxt, obs, reward, done


def default_state(model: Model) -> State:
    """Every ground state fluent at its default value."""
    return {
        k: _as_value(model.fluents[k[0]].range, model.fluents[k[0]].default)
        for k in model.grounding.state.keys
    }


def _key(model: Model, fluent: str, args: tuple[str, ...]) -> GroundKey:
    f = model.fluents[fluent]
    return (fluent, tuple(model.types[t].index(o) for t, o in zip(f.params, args, strict=True)))


def sample_initial_state(model: Model, rng: np.random.Generator) -> State:
    """Defaults, then the facts, then one option of each choice, then each Bernoulli fact."""
    s = default_state(model)
    init = model.initial
    for a in init.facts:
        s[_key(model, a.fluent, a.args)] = a.value
    for choice in init.choices:
        u = rng.random()
        acc = 0.0
        chosen = choice.options[-1]
        for opt in choice.options:
            acc += opt.weight
            if u < acc:
                chosen = opt
                break
        for a in chosen.assignments:
            s[_key(model, a.fluent, a.args)] = a.value
    for b in init.bernoulli:
        s[_key(model, b.fluent, b.args)] = bool(rng.random() < b.p)
    return s


def initial_worlds(model: Model) -> list[tuple[float, State]]:
    """The initial belief's support: every (probability, state) with probability > 0."""
    base = default_state(model)
    for a in model.initial.facts:
        base[_key(model, a.fluent, a.args)] = a.value
    worlds: list[tuple[float, State]] = [(1.0, base)]
    for choice in model.initial.choices:
        worlds = [
            (
                p * opt.weight,
                {**s, **{_key(model, a.fluent, a.args): a.value for a in opt.assignments}},
            )
            for p, s in worlds
            for opt in choice.options
            if opt.weight > 0
        ]
    for b in model.initial.bernoulli:
        k = _key(model, b.fluent, b.args)
        worlds = [
            (p * q, {**s, k: v})
            for p, s in worlds
            for v, q in ((True, b.p), (False, 1 - b.p))
            if q > 0
        ]
    return worlds


def state_to_array(model: Model, state: Mapping[GroundKey, Value]) -> np.ndarray:
    keys = model.grounding.state.keys
    return np.array([int(state[k]) for k in keys], dtype=np.int64)


def array_to_state(model: Model, arr: np.ndarray) -> State:
    return {
        k: _as_value(model.fluents[k[0]].range, arr[i])
        for i, k in enumerate(model.grounding.state.keys)
    }
