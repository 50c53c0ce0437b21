"""A particle belief over compiled-model states and its rejection-sampling updater.

The belief is an int64 array ``[n, state_size]`` (equal weights; duplicates carry the
probability mass). After the world executes ``a`` and shows ``o`` the posterior is
``b'(s') ∝ Σ_s b(s) T(s' | s, a) O(o | s', a)``; the updater samples it exactly (for the
particle set) by rejection: draw ``s`` from the particles, step it with ``a``, keep ``s'`` iff
its observation equals ``o``. When too few survive the try budget, the belief is reinvigorated
from the prior by replaying the whole action/observation history on fresh initial samples
(rejection on the full history: exact samples of the true posterior).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit, types

from rospomdp.compile.api import INIT_FT, INVALID_OBS, RNG, STATE, STATES, STEP_FT
from rospomdp.compile.rng import randint, seed_stream
from rospomdp.errors import ModelError, RospomdpError, did_you_mean

log = logging.getLogger(__name__)

_PAIR = types.UniTuple(types.int64, 2)


class BeliefDepletedError(RospomdpError):
    """No particle (and no replay of the history from the prior) explains an observation.

    The execution loop re-seeds the belief from the model (``ParticleBelief.from_initial``)
    and logs the event; ``action``/``obs`` say which step could not be explained."""

    def __init__(self, action: int, obs: int, tries: int, action_name: str | None = None):
        self.action = action
        self.obs = obs
        self.tries = tries
        what = action_name or f"action {action}"
        obs_text = "invalid" if obs == INVALID_OBS else f"observation {obs}"
        super().__init__(
            f"belief depleted: no particle explains {obs_text} after {what} "
            f"({tries} rejection tries and the history replay found none)"
        )


@njit(
    _PAIR(STEP_FT, STATES, types.int64, types.int64, STATES, types.int64, types.int64, RNG),
    cache=True,
)
def reject_update(step, particles, action, obs, out, n_target, max_tries, rng):  # pragma: no cover
    """Fill ``out[:k]`` with successors whose observation is ``obs``; returns (k, tries).

    Parents are taken in passes over a fresh random permutation of the particles (not drawn
    with replacement): every particle is tried equally often, so each is kept in proportion
    to P(obs | its successor) as Bayes requires, but an uninformative observation maps the set
    one to one instead of resampling it (no drift of the belief while nothing is learnt)."""
    n, size = particles.shape
    s = np.empty(size, np.int64)
    s2 = np.empty(size, np.int64)
    perm = np.arange(n)
    k = 0
    tries = 0
    while k < n_target and tries < max_tries:
        pos = tries % n
        if pos == 0:  # a new pass: Fisher-Yates shuffle
            for i in range(n - 1, 0, -1):
                j = randint(rng, i + 1)
                perm[i], perm[j] = perm[j], perm[i]
        tries += 1
        p = perm[pos]
        for j in range(size):
            s[j] = particles[p, j]
        o, _r, _d = step(s, action, s2, rng)
        if o == obs:
            for j in range(size):
                out[k, j] = s2[j]
            k += 1
    return k, tries


@njit(
    _PAIR(STEP_FT, INIT_FT, STATE, STATE, STATES, types.int64, types.int64, types.int64, RNG),
    cache=True,
)
def replay_fill(
    step, init, actions, observations, out, start, n_target, max_tries, rng
):  # pragma: no cover
    """Fill ``out[start:k]`` with fresh initial samples run through the whole history and kept
    iff every observation matches; returns (k, tries)."""
    size = out.shape[1]
    s = np.empty(size, np.int64)
    s2 = np.empty(size, np.int64)
    k = start
    tries = 0
    while k < n_target and tries < max_tries:
        tries += 1
        init(s, rng)
        ok = True
        for t in range(actions.shape[0]):
            o, _r, _d = step(s, actions[t], s2, rng)
            s, s2 = s2, s
            if o != observations[t]:
                ok = False
                break
        if ok:
            for j in range(size):
                out[k, j] = s[j]
            k += 1
    return k, tries


@njit(types.void(INIT_FT, STATES, RNG), cache=True)
def sample_initial(init, out, rng):  # pragma: no cover - compiled
    for i in range(out.shape[0]):
        init(out[i], rng)


@dataclass(frozen=True)
class UpdateStats:
    """What one update did: survivors of rejection, replayed particles, tries of each."""

    survivors: int
    replayed: int
    tries: int
    replay_tries: int

    @property
    def reinvigorated(self) -> bool:
        return self.replayed > 0


class ParticleBelief:
    """A set of equally weighted particles (``particles``: int64 [n, state_size]).

    ``n_target`` is the size every update refills to; ``history`` the (action, obs) pairs
    since the last re-seed, used to reinvigorate from the prior. ``replayable``: the particles
    are the model's initial belief conditioned on ``history`` (true for ``from_initial`` and
    its updates), so fresh initial samples replayed through the history are exact samples of
    the same belief (the planner's root top-up relies on it; a hand-made belief is not).
    ``rng`` is the stream ``update`` draws from when it is given none (a ``seed_stream`` array
    or an int seed; default seed 0), so a seeded belief replays the same updates.

    Read it by ground fluent name (``object_at(can,corridor)``): ``marginal_table()``,
    ``probability(name)``, ``distribution(name)``, ``most_likely_worlds()``,
    ``goal_probability()``.
    """

    def __init__(
        self,
        compiled: Any,
        particles: np.ndarray,
        n_target: int | None = None,
        history: Sequence[tuple[int, int]] = (),
        replayable: bool = False,
        rng: np.ndarray | int | None = None,
    ):
        parts = np.ascontiguousarray(particles, dtype=np.int64)
        if parts.ndim != 2 or parts.shape[1] != compiled.state_size or parts.shape[0] == 0:
            raise ValueError(
                f"particles must be a non-empty int64 array (n, {compiled.state_size}); "
                f"got shape {parts.shape}"
            )
        self.compiled = compiled
        self.particles = parts
        self.n_target = int(n_target or parts.shape[0])
        self.history: list[tuple[int, int]] = [(int(a), int(o)) for a, o in history]
        self.replayable = bool(replayable)
        self.rng = _stream(rng)

    @classmethod
    def from_initial(cls, compiled: Any, n: int, rng: np.ndarray | int = 0) -> ParticleBelief:
        """``n`` samples of the model's initial belief drawn with stream ``rng`` (a
        ``seed_stream`` array, advanced in place, or an int seed); later updates without an
        ``rng`` of their own continue that stream."""
        if n < 1:
            raise ValueError(f"a belief needs at least one particle; got n={n}")
        stream = _stream(rng)
        out = np.empty((int(n), int(compiled.state_size)), np.int64)
        sample_initial(compiled.init, out, stream)
        return cls(compiled, out, replayable=True, rng=stream)

    def __len__(self) -> int:
        return int(self.particles.shape[0])

    def __repr__(self) -> str:
        """``ParticleBelief(80 particles, 2 worlds; object_at(can,corridor)=0.60, ...)``:
        the size, the distinct states, and the fluents the particles disagree on."""
        n_worlds = len(np.unique(self.particles, axis=0))
        parts = [f"{len(self)} particles, {n_worlds} distinct state{'s' * (n_worlds != 1)}"]
        uncertain = ", ".join(f"{k}={v:.2f}" for k, v in self.uncertain().items())
        if uncertain:
            parts.append(uncertain)
        if self._goal_test() is not None:
            parts.append(f"P(goal)={self.goal_probability():.2f}")
        return f"ParticleBelief({'; '.join(parts)})"

    def copy(self) -> ParticleBelief:
        return ParticleBelief(
            self.compiled,
            self.particles.copy(),
            self.n_target,
            self.history,
            self.replayable,
            self.rng.copy(),
        )

    # ---- update ------------------------------------------------------------------------
    def update(
        self,
        action: int | str,
        obs: int | str,
        rng: np.ndarray | int | None = None,
        max_tries: int | None = None,
        min_survivors: int | None = None,
        replay_tries: int | None = None,
    ) -> UpdateStats:
        """Condition on the executed ``action`` and the real ``obs`` (-1 = invalid action).

        ``action`` may be a ground action name and ``obs`` an observation symbol (of a compiled
        model: ``"sense_object(armadillo,can,corridor)"``, ``"observed_true"``); ``rng``
        defaults to the belief's own stream.

        Rejection first (``max_tries``, default ``max(10000, 200 n)``); if fewer than
        ``min_survivors`` (default ``n_target``) were kept, the rest is drawn by history
        replay (``replay_tries``, default the same). Raises ``BeliefDepletedError`` (belief
        unchanged) when nothing explains ``obs``; otherwise replaces the particles."""
        if isinstance(action, str):
            action = int(self.compiled.action_index(action))
        if isinstance(obs, str):
            obs = int(self.compiled.obs_id(action, obs))
        rng = self.rng if rng is None else _stream(rng)
        n = self.n_target
        max_tries = int(max_tries if max_tries is not None else max(10_000, 200 * n))
        min_survivors = n if min_survivors is None else int(min_survivors)
        replay_tries = int(replay_tries if replay_tries is not None else max_tries)
        step = self.compiled.step
        out = np.empty((n, self.particles.shape[1]), np.int64)
        k, tries = reject_update(
            step, self.particles, int(action), int(obs), out, n, max_tries, rng
        )
        k, tries = int(k), int(tries)
        history = [*self.history, (int(action), int(obs))]
        k2, rtries = k, 0
        if k < min_survivors and replay_tries > 0:
            acts = np.array([a for a, _ in history], np.int64)
            obss = np.array([o for _, o in history], np.int64)
            k2, rtries = replay_fill(
                step, self.compiled.init, acts, obss, out, k, n, replay_tries, rng
            )
            k2, rtries = int(k2), int(rtries)
            log.debug("belief: %d/%d survived rejection; history replay added %d", k, n, k2 - k)
        if k2 == 0:
            names = getattr(self.compiled, "action_names", None)
            name = names[action] if names is not None and 0 <= action < len(names) else None
            raise BeliefDepletedError(int(action), int(obs), tries + rtries, name)
        self.particles = out[:k2].copy() if k2 < n else out
        self.history = history
        return UpdateStats(k, k2 - k, tries, rtries)

    # ---- summaries ---------------------------------------------------------------------
    def state_names(self) -> list[str]:
        """The ground fluent name of every state slot (``s[i]`` when the model has none)."""
        names = getattr(self.compiled, "state_names", None)
        if names:
            return list(names)
        model = getattr(self.compiled, "model", None)
        if model is not None:
            g = model.grounding
            return [g.key_name(model, k) for k in g.state.keys]
        return [f"s[{i}]" for i in range(self.particles.shape[1])]

    def _slot(self, fluent: int | str) -> int:
        if not isinstance(fluent, str):
            return int(fluent)
        names = self.state_names()
        key = fluent.replace(" ", "")
        if key in names:
            return names.index(key)
        raise ModelError(
            f"'{fluent}' is not a ground state fluent of this belief",
            None,
            did_you_mean(key, names) or f"expected one of {', '.join(names[:8])}, ...",
        )

    def _value_name(self, slot: int, v: int) -> bool | int | str:
        """A state value as the model names it (a bool, an object name), else the int."""
        model = getattr(self.compiled, "model", None)
        if model is None:
            return int(v)
        f = model.fluents[model.grounding.state.keys[slot][0]]
        if f.range == "bool":
            return bool(v)
        if f.range in model.types:
            objs = model.types[f.range].objects
            if 0 <= v < len(objs):
                return objs[v].lstrip("@")
        return int(v)

    def marginals(self) -> np.ndarray:
        """P(slot != 0) for every state slot: for a bool fluent, the probability it holds."""
        return (self.particles != 0).mean(axis=0)

    def marginal_table(self, names: Sequence[str] | None = None) -> dict[str, float]:
        """{ground fluent name: P(true)} in state order (for a non-bool fluent: P(value != 0))."""
        names = list(names) if names is not None else self.state_names()
        return {nm: float(p) for nm, p in zip(names, self.marginals(), strict=True)}

    def uncertain(self) -> dict[str, float]:
        """The entries of ``marginal_table`` strictly between 0 and 1 (what is not known)."""
        return {k: p for k, p in self.marginal_table().items() if 0.0 < p < 1.0}

    def probability(self, fluent: str | int) -> float:
        """P(a bool ground fluent holds), by name (``object_at(can,corridor)``) or slot."""
        return float(self.marginals()[self._slot(fluent)])

    def distribution(self, fluent: int | str) -> dict[Any, float]:
        """{value: probability} of one state fluent, by slot (int values) or by ground fluent
        name (values as the model names them: ``True``/``False``, object names)."""
        slot = self._slot(fluent)
        vals, counts = np.unique(self.particles[:, slot], return_counts=True)
        name = isinstance(fluent, str)
        return {
            (self._value_name(slot, int(v)) if name else int(v)): float(c / len(self))
            for v, c in zip(vals, counts, strict=True)
        }

    def worlds(self, top: int | None = 5) -> list[tuple[np.ndarray, float]]:
        """The distinct states, most frequent first, with their probabilities."""
        rows, counts = np.unique(self.particles, axis=0, return_counts=True)
        order = np.lexsort((np.arange(len(counts)), -counts))
        if top is not None:
            order = order[:top]
        return [(rows[i], counts[i] / len(self)) for i in order]

    def most_likely_worlds(
        self, top: int | None = 3, varying_only: bool = True
    ) -> list[tuple[dict[str, Any], float]]:
        """``worlds(top)`` by name: ({ground fluent: value}, probability), most likely first.
        ``varying_only`` keeps the fluents whose value differs between particles (the rest
        is known)."""
        names = self.state_names()
        cols = list(range(len(names)))
        if varying_only:
            cols = [j for j in cols if np.any(self.particles[:, j] != self.particles[0, j])]
        return [
            ({names[j]: self._value_name(j, int(row[j])) for j in cols}, float(p))
            for row, p in self.worlds(top)
        ]

    def _goal_test(self) -> Callable[[np.ndarray], bool] | None:
        hook = getattr(self.compiled, "goal", None)
        if hook is not None:
            return hook  # type: ignore[no-any-return]
        model = getattr(self.compiled, "model", None)
        if model is None or model.goal is None:
            return None
        from rospomdp.model.interpreter import array_to_state, holds

        cond = model.goal.condition
        return lambda row: holds(model, cond, array_to_state(model, row))

    def goal_probability(self, goal: Callable[[np.ndarray], bool] | None = None) -> float:
        """P(goal holds) under the belief, from ``goal(state_row)``, else the compiled
        model's ``goal`` hook, else the model's goal condition. Raises ``RospomdpError`` for a
        model without a goal (an RDDL model that runs to its horizon)."""
        goal = goal or self._goal_test()
        if goal is None:
            name = getattr(getattr(self.compiled, "model", None), "name", "this model")
            raise RospomdpError(f"{name} has no goal; it runs to its horizon")
        rows, counts = np.unique(self.particles, axis=0, return_counts=True)
        hit = sum(
            int(c) for r, c in zip(rows, counts, strict=True) if goal(np.ascontiguousarray(r))
        )
        return hit / len(self)


def _stream(rng: np.ndarray | int | None) -> np.ndarray:
    """A SplitMix64 stream: ``rng`` itself (shared, advanced in place) or one made from a seed."""
    if rng is None:
        return seed_stream(0)
    if isinstance(rng, (int, np.integer)):
        return seed_stream(int(rng))
    return rng
