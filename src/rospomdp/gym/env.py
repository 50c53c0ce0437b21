"""``POMDPEnv``: a compiled model stepped by a simulated world, behind ``gymnasium.Env``.

Seeding follows Gymnasium: ``reset(seed=s)`` re-seeds ``self.np_random``, and every episode
draws its true initial state and its step stream from it, so the same seed gives the same
episode and ``reset()`` without a seed continues the sequence.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces

from rospomdp.errors import ModelError, RospomdpError
from rospomdp.execution.executor import ActionCall
from rospomdp.execution.world import SimulatedWorld, world_model
from rospomdp.model.pomdp import INVALID, Model

#: the Gymnasium id this package registers
ENV_ID = "rospomdp/POMDP-v0"
#: the observation of ``reset`` (and of actions that observe nothing)
NO_OBS = "none"


class POMDPEnv(gymnasium.Env[np.int64, np.int64]):
    """A rospomdp model as an environment with discrete actions and observations.

    ``model``: a model path (PLP folder or RDDL), a ``Model`` or a ``CompiledModel``.
    ``world``: fix the true world to option N of the initial choice (as ``--world``).
    ``max_steps``: truncate after this many steps (default: the model's episode length).
    ``info`` of every step names the action and the observation symbol, and gives the
    compiled model's observation id (``obs_id``, what ``Planner.update`` takes).
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        model: str | os.PathLike[str] | Model | Any,
        world: int | None = None,
        max_steps: int | None = None,
        invalid_penalty: float | None = None,
        cache_dir: str | None = None,
        render_mode: str | None = None,
    ):
        self.compiled = _compiled(model, invalid_penalty, cache_dir)
        m = self.compiled.model
        world_model(m, world)  # an impossible --world fails here, not at reset
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise RospomdpError(f"render_mode {render_mode!r}; expected None or 'ansi'")
        if max_steps is not None and max_steps < 1:
            raise RospomdpError(f"max_steps={max_steps}; expected an int >= 1")
        self.world = world
        self.render_mode = render_mode
        self.max_steps = int(max_steps or m.episode_steps or m.horizon)
        self.action_names: tuple[str, ...] = tuple(self.compiled.action_names)
        self.observation_symbols: tuple[str, ...] = _symbols(self.compiled)
        self._symbol_index = {s: i for i, s in enumerate(self.observation_symbols)}
        self.action_space: spaces.Discrete = spaces.Discrete(len(self.action_names))
        self.observation_space: spaces.Discrete = spaces.Discrete(len(self.observation_symbols))
        self._sim: SimulatedWorld | None = None
        self._t = 0
        self._last = ""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.int64, dict[str, Any]]:
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        self._sim = SimulatedWorld(self.compiled, seed=episode_seed, world=self.world)
        self._t = 0
        self._last = f"t=0 observation {NO_OBS}"
        return np.int64(0), {"observation": NO_OBS}

    def step(self, action: Any) -> tuple[np.int64, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._sim is None:
            raise RospomdpError("call reset() before step()")
        if not self.action_space.contains(np.int64(action)):
            raise RospomdpError(
                f"action {action!r} is not in Discrete({self.action_space.n}); see env.action_names"
            )
        a = int(action)
        g = self.compiled.ground_actions[a]
        out = self._sim.execute(ActionCall(g.schema, tuple(g.arg_names)))
        symbol = out.observation or NO_OBS
        self._t += 1
        terminated = bool(out.done)
        truncated = not terminated and self._t >= self.max_steps
        reward = float(out.reward or 0.0)
        self._last = f"t={self._t} {g.name} -> {symbol} r={reward:+g}"
        info = {"action": g.name, "observation": symbol, "obs_id": int(out.extra["obs_id"])}
        return np.int64(self._symbol_index[symbol]), reward, terminated, truncated, info

    def render(self) -> str | None:
        """``ansi``: the last step as one line (``t=3 sense_object(...) -> observed_true``)."""
        return self._last if self.render_mode == "ansi" else None

    def __repr__(self) -> str:
        return (
            f"POMDPEnv({self.compiled.model.name!r}: {self.action_space.n} actions, "
            f"{self.observation_space.n} observations, at most {self.max_steps} steps)"
        )


def _compiled(model: Any, invalid_penalty: float | None, cache_dir: str | None) -> Any:
    from rospomdp.compile import CompiledModel, compile_model
    from rospomdp.execution.session import compile_path

    if isinstance(model, CompiledModel):
        return model
    if isinstance(model, Model):
        return compile_model(model, cache_dir=cache_dir)
    if isinstance(model, (str, Path, os.PathLike)):
        return compile_path(Path(model), invalid_penalty, cache_dir)
    raise TypeError(f"model must be a path, a Model or a CompiledModel; got {type(model)}")


def _symbols(compiled: Any) -> tuple[str, ...]:
    """``none``, ``invalid``, then every action's symbols in first-seen order."""
    out = {NO_OBS: None, INVALID: None}
    seen_codings: set[int] = set()
    for a in range(compiled.n_actions):
        key = id(compiled.coding(a))
        if key in seen_codings:
            continue
        seen_codings.add(key)
        try:
            syms = compiled.observation_symbols(a)
        except ModelError as e:
            raise ModelError(
                f"model '{compiled.model.name}' cannot be a Gymnasium environment with a "
                f"Discrete observation space: {e}"
            ) from e
        out.update(dict.fromkeys(syms))
    return tuple(out)


def make(model: str | os.PathLike[str] | Model | Any, **kwargs: Any) -> gymnasium.Env:
    """``gymnasium.make("rospomdp/POMDP-v0", model=model, **kwargs)``: the environment with
    Gymnasium's standard wrappers (order enforcing, environment checker)."""
    return gymnasium.make(ENV_ID, model=model, **kwargs)


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="rospomdp.gym.env:POMDPEnv")
