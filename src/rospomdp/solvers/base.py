"""What every online planner shares: its config, budget, result info, protocol and registry.

Solvers see only a compiled model (``CompiledLike``: the numba ``step``/``legal``/``init`` of
``rospomdp.compile.api`` plus sizes) and a ``ParticleBelief``; they never import readers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from rospomdp.errors import RospomdpError, did_you_mean

#: rollout policy names -> the int code the search kernel switches on (add new policies here
#: and in ``pomcp_kernel._rollout``).
ROLLOUTS: dict[str, int] = {"random": 0, "random-legal": 1, "mdp": 2}

#: how a tree node chooses its candidate actions -> kernel code. "union": actions legal in
#: *some* state that reached the node (default: the planner sees the penalty of actions whose
#: legality depends on hidden state); "state": only actions legal in the simulated state (the
#: original ROS-POMDP behaviour; blind to hidden-state illegality); "all": every action.
CANDIDATES: dict[str, int] = {"union": 0, "state": 1, "all": 2}

#: how a new leaf is valued when the MDP table is on -> kernel ``I_LEAF`` code
MDP_LEAVES: dict[str, int] = {"value": 1, "rollout": 2, "blind": 3}

#: how the automatic UCB constant is scaled -> kernel code (see ``SolverConfig.ucb_c_mode``)
UCB_MODES: dict[str, int] = {"reward": 0, "return": 1, "value": 2}

#: search time per move when the config sets no budget
DEFAULT_SECONDS = 1.0
#: ``prior_visits=None`` (auto): virtual visits of a new edge when the model has no MDP table
AUTO_PRIOR_VISITS = 10
#: ``ucb_c_scale=None`` (auto): the scale of the automatic c when priors are on (else 1)
AUTO_C_SCALE_WITH_PRIORS = 0.2


class SolverError(RospomdpError):
    """A planner could not be built or could not choose an action."""


class SolverConfigError(SolverError, ValueError):
    """A planner configuration field has a bad value."""


class PlanningError(SolverError):
    """The planner found no action to take (and its fallback is ``"raise"``)."""


@runtime_checkable
class CompiledLike(Protocol):
    """The part of ``rospomdp.compile.CompiledModel`` a solver or belief needs."""

    step: Any
    legal: Any
    init: Any
    n_actions: int
    state_size: int
    discount: float
    horizon: int
    action_names: tuple[str, ...]


@dataclass(frozen=True)
class SolverConfig:
    """Planner settings; every field maps one for one onto a CLI flag.

    * ``ucb_c`` / ``ucb_c_scale``: UCB1 exploration constant on the return scale. ``None``
      (default) is scale-aware: ``ucb_c_scale`` times a spread of the model's values chosen
      by ``ucb_c_mode``, which makes one default fit models of any reward scale.
      ``ucb_c_scale=None`` (default) is 0.2 when ``prior_visits`` is on and 1 when it is
      off: the priors' values are sharper, so less exploration finds the same actions.
    * ``ucb_c_mode``: what the automatic c is scaled to. ``"reward"``: ``Rmax - Rmin``, the
      smallest and largest one-step rewards seen so far in simulation (ARMadillo's
      -3400..+1300 gives 4700; default). ``"return"``: the standard deviation of the discounted returns of the
      simulations so far (from the root; the reward spread until 32 were seen). A rare huge
      penalty (RockSample's -100 moves) sets the reward spread for good, but barely moves the
      spread of returns once the search avoids it; but it shrinks as the search concentrates
      (self-reinforcing). ``"value"``: the spread (max - min) of the
      fully observable MDP values of the enumerated reachable states (``rollout="mdp"``), a
      model-derived range of achievable returns that a -100 move does not widen and that
      does not collapse; the reward spread while the table is off or unknown.
    * ``max_depth``: search depth (tree + rollout) in steps; ``None`` = the model's horizon.
    * ``rollout``: how a new leaf is valued, one of ``ROLLOUTS``: ``random`` (uniform over all
      actions), ``random-legal`` (uniform over the state's legal actions), ``mdp`` (the
      fully observable MDP value of the leaf's state for the depth left, computed from the
      model by enumerating the states reachable from the belief; random-legal rollouts when
      there are more than ``mdp_max_states``).
    * ``mdp_max_states`` / ``mdp_samples``: size limit of that enumeration, and the draws of
      each (state, legal action) used to estimate its outcome distribution.
    * ``prior_visits``: a new tree edge starts with this many virtual visits at a value from
      the model itself: the MDP table's Q value for the action when the table is on, else
      the reward of one probe step of the action (averaged over the root's particles at the
      root, up to 256 probes without a table). So an action the model prices at -100 is not
      tried once at every node (0: off, every new edge is tried once first, plain POMCP).
      ``None`` (default, auto): 0 while the MDP table is on, 10 when the model has none
      (too many states, or another ``rollout``). With a table its leaf values already price
      such moves, and a deep node's table prior comes from the one state that created it,
      so with hidden state it is overconfident (ARMadillo world 2 at 1 s: 5 invalid picks
      in 30 episodes with 10, against 13 in 200 without). Without one, nothing else keeps
      the tree from trying every -100 move at every node (RockSample(15,15): 0.00 in 100
      steps without priors). RockSample with a table runs with ``prior_visits=10,
      ucb_c_mode="value"``.
    * ``prior_states``: how many simulated states a node's priors average (default 1: the
      state that created the node, as above). With m > 1 each of the first m states to
      reach a node adds its Q values (or probe rewards) to the mean, so a deep node's prior
      is the fully observable value of the node's belief (QMDP) rather than of one hidden
      state, and a reused root's priors are re-averaged over the new belief's particles.
      Each of those visits costs one table lookup per action (one probe step per action
      without a table).
    * ``mdp_leaf``: with ``rollout="mdp"``, how the table values a new leaf, one of
      ``MDP_LEAVES``: ``value``, the leaf state's own value (it knows the hidden state, so
      below the leaf information looks free: QMDP-like, optimistic); ``blind``, the return
      of the table's policy for *another* root particle, stepped along the same path and
      acted out in the leaf's state (a policy that does not know the hidden state, so the
      tree above pays to find out; the leaf state's value ends it if that policy stops
      first); ``rollout``, random-legal rollouts, the table kept for ``prior_visits``.
    * ``rollout_noop_redraws``: a rollout action that leaves the state unchanged with reward
      <= 0 (a free sensing action, a move into a wall) is redrawn up to this many times per
      step; a rollout sees no observations, so such a step can only delay and cost. So is
      a step back to any state the rollout has been in: it walks in no circles (default 8;
      0: off, plain uniform rollouts). A step out of redraws takes its best-rewarded draw
      (a boxed-in rollout revisits for free rather than paying a wall's penalty).
    * ``candidates``: which actions a tree node considers, one of ``CANDIDATES``.
    * ``max_nodes`` / ``max_edges``: tree capacity (nodes; (node, action) pairs, default
      ``4 * max_nodes``). A full tree keeps searching with rollouts from its frontier.
    * ``particles``: belief size the execution loop keeps (used by ``ParticleBelief``).
    * ``root_particles`` / ``root_replay_tries``: when the belief holds fewer than
      ``root_particles`` states, the planner tops up its *search* sample (not the belief) with
      exact posterior samples: fresh initial states run through the belief's action /
      observation history and kept iff every observation matches (at most
      ``root_replay_tries`` replays, inside the time budget). A 0.96 posterior kept as 80
      particles often shows 80/80 on one world, so the search sees no risk; 1000 exact
      samples show the other world about 40 times. 0 (or a belief without history) turns it off.
    * ``time_per_move`` / ``sims_per_move``: the default budget; when both are set the first
      reached stops the search; when neither is, 1 s. ``sims_per_move`` alone makes plans
      fully deterministic.
    * ``budget_clock``: what a seconds budget counts: ``"wall"`` (default: what a robot
      waits) or ``"cpu"``, the planning thread's CPU time (``time.thread_time``), so a
      benchmark on a shared machine charges each planner the compute it actually got;
      ``PlanInfo.wall_time`` is then CPU seconds.
    * ``reuse_tree``: keep the subtree under the executed (action, observation) child.
    * ``fallback``: ``"raise"`` (``PlanningError``) or the name of a safe action to return
      when no root action was simulated.
    * ``legal_tries``: rejection tries for a uniform legal rollout action before the exact
      enumeration (cached per state) takes over; the result is exactly uniform either way.
      ``None`` (default) picks by the legal fraction of sampled initial states: 0 tries when
      few actions are legal (ARMadillo: 5 of 307), up to 4 when most are (RockSample).
    * ``legal_cache``: distinct states whose legal-action sets are cached (power of two).
    * ``seed``: the planner's random stream (``rospomdp.compile.rng.seed_stream``).
    """

    ucb_c: float | None = None
    ucb_c_scale: float | None = None
    ucb_c_mode: str = "reward"
    max_depth: int | None = None
    rollout: str = "mdp"
    candidates: str = "union"
    max_nodes: int = 1 << 19
    max_edges: int | None = None
    particles: int = 80
    root_particles: int = 0
    root_replay_tries: int = 20_000
    time_per_move: float | None = None
    budget_clock: str = "wall"
    sims_per_move: int | None = None
    reuse_tree: bool = True
    fallback: str = "raise"
    legal_tries: int | None = None
    legal_cache: int = 1 << 16
    mdp_max_states: int = 1 << 15
    mdp_samples: int = 16
    prior_visits: int | None = None
    prior_states: int = 1
    mdp_leaf: str = "value"
    rollout_noop_redraws: int = 8
    seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def priors_and_scale(self, table: bool) -> tuple[int, float]:
        """The prior visits and c scale in force, with the MDP table on (``table``) or off:
        the auto values (``None``) resolved."""
        n0 = self.prior_visits
        if n0 is None:
            n0 = 0 if table else AUTO_PRIOR_VISITS
        scale = self.ucb_c_scale
        if scale is None:
            scale = AUTO_C_SCALE_WITH_PRIORS if n0 > 0 else 1.0
        return n0, scale

    def __post_init__(self) -> None:
        def bad(name: str, expected: str, hint: str | None = None) -> SolverConfigError:
            value = getattr(self, name)
            msg = f"solver config: {name}={value!r}; expected {expected}"
            return SolverConfigError(msg + (f" ({hint})" if hint else ""))

        if self.ucb_c is not None and not (math.isfinite(self.ucb_c) and self.ucb_c >= 0):
            raise bad("ucb_c", "a finite number >= 0 or None (scale-aware)")
        if self.ucb_c_scale is not None and not (
            math.isfinite(self.ucb_c_scale) and self.ucb_c_scale >= 0
        ):
            raise bad("ucb_c_scale", "a finite number >= 0 or None (auto)")
        if self.ucb_c_mode not in UCB_MODES:
            hint = did_you_mean(self.ucb_c_mode, UCB_MODES)
            raise bad("ucb_c_mode", f"one of {sorted(UCB_MODES)}", hint)
        if self.root_particles < 0:
            raise bad("root_particles", "an int >= 0 (0: search the belief's particles only)")
        if self.root_replay_tries < 0:
            raise bad("root_replay_tries", "an int >= 0")
        if self.max_depth is not None and self.max_depth < 1:
            raise bad("max_depth", "an int >= 1 or None (the model's horizon)")
        if self.rollout not in ROLLOUTS:
            raise bad("rollout", f"one of {sorted(ROLLOUTS)}", did_you_mean(self.rollout, ROLLOUTS))
        if self.mdp_leaf not in MDP_LEAVES:
            hint = did_you_mean(self.mdp_leaf, MDP_LEAVES)
            raise bad("mdp_leaf", f"one of {sorted(MDP_LEAVES)}", hint)
        if self.candidates not in CANDIDATES:
            hint = did_you_mean(self.candidates, CANDIDATES)
            raise bad("candidates", f"one of {sorted(CANDIDATES)}", hint)
        if self.max_nodes < 16:
            raise bad("max_nodes", "an int >= 16")
        if self.max_edges is not None and self.max_edges < 16:
            raise bad("max_edges", "an int >= 16 or None")
        if self.particles < 1:
            raise bad("particles", "an int >= 1")
        if self.time_per_move is not None and not self.time_per_move > 0:
            raise bad("time_per_move", "seconds > 0 or None")
        if self.budget_clock not in ("wall", "cpu"):
            hint = did_you_mean(self.budget_clock, ("wall", "cpu"))
            raise bad("budget_clock", "'wall' or 'cpu'", hint)
        if self.sims_per_move is not None and self.sims_per_move < 1:
            raise bad("sims_per_move", "an int >= 1 or None")
        if self.legal_tries is not None and self.legal_tries < 0:
            raise bad("legal_tries", "an int >= 0 or None (automatic)")
        if self.mdp_max_states < 1:
            raise bad("mdp_max_states", "an int >= 1")
        if self.mdp_samples < 1:
            raise bad("mdp_samples", "an int >= 1")
        if self.prior_visits is not None and self.prior_visits < 0:
            raise bad("prior_visits", "an int >= 0 (0: off) or None (auto)")
        if self.prior_states < 1:
            raise bad("prior_states", "an int >= 1 (1: the state that created the node)")
        if self.rollout_noop_redraws < 0:
            raise bad("rollout_noop_redraws", "an int >= 0 (0: off)")
        if self.legal_cache < 16 or self.legal_cache & (self.legal_cache - 1):
            raise bad("legal_cache", "a power of two >= 16")


@dataclass(frozen=True)
class Budget:
    """How long one ``plan`` call may search: simulations, seconds, or both (first reached)."""

    sims: int | None = None
    seconds: float | None = None

    def __post_init__(self) -> None:
        if self.sims is None and self.seconds is None:
            raise SolverConfigError("budget: give sims, seconds or both")
        if self.sims is not None and self.sims < 1:
            raise SolverConfigError(f"budget: sims={self.sims!r}; expected an int >= 1")
        if self.seconds is not None and not self.seconds > 0:
            raise SolverConfigError(f"budget: seconds={self.seconds!r}; expected seconds > 0")

    @classmethod
    def of(cls, budget: Budget | int | float | None, config: SolverConfig) -> Budget:
        """An int is simulations, a float seconds, None the config's per-move budget."""
        if isinstance(budget, Budget):
            return budget
        if budget is None:
            if config.sims_per_move is None and config.time_per_move is None:
                return cls(seconds=DEFAULT_SECONDS)
            return cls(config.sims_per_move, config.time_per_move)
        if isinstance(budget, bool):
            raise SolverConfigError(f"budget: {budget!r} is neither simulations nor seconds")
        if isinstance(budget, (int, np.integer)):
            return cls(sims=int(budget))
        return cls(seconds=float(budget))


@dataclass(frozen=True)
class PlanInfo:
    """What one ``plan`` call did. ``q``/``n`` are per ground action (NaN / 0 where the root
    never considered the action)."""

    action: int
    action_name: str
    simulations: int
    max_depth: int
    wall_time: float
    q: np.ndarray
    n: np.ndarray
    tree_nodes: int
    tree_edges: int
    reused: bool
    fallback: bool = False
    ucb_c: float = 0.0
    action_names: tuple[str, ...] = field(default=(), repr=False, compare=False)

    def __repr__(self) -> str:
        """One line: the choice, the search's size, and the three most visited root actions
        (``to_dict`` has everything)."""
        top = [int(i) for i in np.argsort(-self.n, kind="stable")[:3] if self.n[i] > 0]
        names = self.action_names
        root = ", ".join(
            f"{names[i] if names else i}: q={self.q[i]:.4g} n={int(self.n[i])}" for i in top
        )
        extra = (" reused" if self.reused else "") + (" fallback" if self.fallback else "")
        return (
            f"PlanInfo({self.action_name!r}, {self.simulations} simulations in "
            f"{self.wall_time:.2f} s, depth {self.max_depth}, {self.tree_nodes} nodes{extra}; "
            f"root {root})"
        )

    def to_dict(self, top: int | None = 10) -> dict[str, Any]:
        """JSON-friendly form; ``top`` keeps the most visited root actions only."""
        order = [int(i) for i in np.argsort(-self.n, kind="stable") if self.n[i] > 0]
        if top is not None:
            order = order[:top]
        return {
            "action": self.action,
            "action_name": self.action_name,
            "simulations": self.simulations,
            "max_depth": self.max_depth,
            "wall_time": round(self.wall_time, 6),
            "tree_nodes": self.tree_nodes,
            "tree_edges": self.tree_edges,
            "reused": self.reused,
            "fallback": self.fallback,
            "ucb_c": self.ucb_c,
            "root": [self._root_entry(i) for i in order],
        }

    def _root_entry(self, i: int) -> dict[str, Any]:
        entry: dict[str, Any] = {"a": i, "n": int(self.n[i]), "q": float(self.q[i])}
        if self.action_names:
            entry["name"] = self.action_names[i]
        return entry


class Planner(Protocol):
    """An online planner: choose an action for a belief, then follow the executed step."""

    config: SolverConfig

    def plan(
        self, belief: Any, budget: Budget | int | float | None = None, depth: int | None = None
    ) -> tuple[int, PlanInfo]:
        """Search from ``belief`` within ``budget`` (``depth``: steps to look ahead, default
        the config's); return the chosen action and what it did."""
        ...

    def update(self, action: int, obs: int) -> bool:
        """The world executed ``action`` and showed ``obs``: keep what still applies (tree
        reuse). Returns whether anything was kept."""
        ...

    def reset(self) -> None:
        """Forget everything searched so far (new episode)."""
        ...


PlannerFactory = Callable[[CompiledLike, SolverConfig], Planner]
_REGISTRY: dict[str, PlannerFactory] = {}


def register_planner(name: str, factory: PlannerFactory) -> None:
    """Make a planner available to ``make_planner`` (and the CLI) under ``name``."""
    _REGISTRY[name] = factory


def available_planners() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def make_planner(name: str, compiled: CompiledLike, config: SolverConfig | None = None) -> Planner:
    """Build the planner registered as ``name`` for ``compiled``."""
    if name not in _REGISTRY:
        hint = did_you_mean(name, _REGISTRY)
        msg = f"unknown planner {name!r}; expected one of {list(available_planners())}"
        raise SolverConfigError(msg + (f" ({hint})" if hint else ""))
    return _REGISTRY[name](compiled, config or SolverConfig())
