"""What every online planner shares: its config, budget, result info, protocol and registry.

Solvers see only a compiled model (``CompiledLike``: the numba ``step``/``legal``/``init`` of
``rospomdp.compile.api`` plus sizes) and a ``ParticleBelief``; they never import readers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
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

#: how the automatic UCB constant is scaled -> kernel code (see ``PomcpConfig.ucb_c_mode``)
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


#: DESPOT lower-bound policies -> kernel bit set (``despot_kernel.LOWER_*``: 1 table policy,
#: 2 random-legal rollouts, 4 best repeated action; a node takes the best of those set;
#: ``auto``: the table policy when the MDP table is on, else rollouts and repeated actions)
DESPOT_LOWER: dict[str, int] = {"table": 1, "rollout": 2, "repeat": 4, "best": 7, "auto": -1}
#: what ``auto`` means without an MDP table
DESPOT_LOWER_NO_TABLE = 6


@dataclass(frozen=True)
class DespotConfig:
    """AR-DESPOT's own settings (Ye, Somani, Hsu & Lee, JAIR 2017; defaults as in their
    code and ARDESPOT.jl); the shared ones (budget, depth, seed, threads, table size) are
    ``SolverConfig``'s."""

    scenarios: int = field(
        default=500, metadata={"help": "K, the sampled scenarios (root state + random stream)"}
    )
    lam: float = field(
        default=0.01,
        metadata={"help": "lambda, the regularisation: value charged per policy-tree node"},
    )
    xi: float = field(
        default=0.95,
        metadata={"help": "xi, the share of the root's gap a node's excess uncertainty targets"},
    )
    depth: int | None = field(
        default=90,
        metadata={"help": "search depth D in steps (capped by the planner depth; none: no cap)"},
    )
    lower: str = field(
        default="auto",
        metadata={
            "help": "lower-bound policy: table (the MDP table's best action for the first "
            "running scenario, played in all), rollout (random-legal per scenario), repeat "
            "(the best single action played at every step), best (the best of the three), "
            "auto (table when the MDP table is on, else the better of rollout and repeat)",
            "choices": tuple(DESPOT_LOWER),
        },
    )
    gap: float = field(
        default=0.0, metadata={"help": "stop once the root's upper - lower bound is at most this"}
    )
    abstraction_states: int = field(
        default=1 << 15,
        metadata={
            "help": "most abstract states per component of the additive abstraction upper "
            "bound used where the MDP table does not fit (0: off, the Rmax bound alone)"
        },
    )
    exact_scenarios: bool = field(
        default=True,
        metadata={
            "help": "top the belief's particles up to K states with exact posterior samples "
            "(history replay, at most root-replay-tries) before drawing the scenarios"
        },
    )
    max_nodes: int = field(default=1 << 18, metadata={"help": "belief-node capacity of the tree"})
    pool_mb: int = field(
        default=256,
        metadata={"help": "memory for the scenario states stored in the tree, in MB"},
    )

    def __post_init__(self) -> None:
        def bad(name: str, expected: str) -> SolverConfigError:
            return SolverConfigError(
                f"despot config: {name}={getattr(self, name)!r}; expected {expected}"
            )

        if self.scenarios < 1:
            raise bad("scenarios", "an int >= 1")
        if not (math.isfinite(self.lam) and self.lam >= 0):
            raise bad("lam", "a finite number >= 0")
        if not 0 <= self.xi <= 1:
            raise bad("xi", "a number in [0, 1]")
        if self.depth is not None and self.depth < 1:
            raise bad("depth", "an int >= 1 or None")
        if self.lower not in DESPOT_LOWER:
            hint = did_you_mean(self.lower, DESPOT_LOWER)
            raise bad("lower", f"one of {sorted(DESPOT_LOWER)}" + (f" ({hint})" if hint else ""))
        if not self.gap >= 0:
            raise bad("gap", "a number >= 0")
        if self.max_nodes < 16:
            raise bad("max_nodes", "an int >= 16")
        if self.abstraction_states < 0:
            raise bad("abstraction_states", "an int >= 0 (0: off)")
        if self.pool_mb < 1:
            raise bad("pool_mb", "an int >= 1")


def _opt(default: Any, help: str, choices: Any = None) -> Any:
    """A config field with its CLI help (and choices) as metadata: the one place the flag's
    text lives (``cli.plan.add_solver_args`` reads it)."""
    meta: dict[str, Any] = {"help": help}
    if choices is not None:
        meta["choices"] = tuple(choices)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class PomcpConfig:
    """POMCP's own settings (Silver & Veness 2010, with this package's model priors, MDP
    leaf values and rollout redraws); the shared ones (budget, depth, belief size, MDP table
    size, legal-action cache, threads, seed, risk bound) are ``SolverConfig``'s.
    ``benchmarks/results/README.md`` has the measurements behind the defaults."""

    ucb_c: float | None = _opt(
        None,
        "UCB1 exploration constant on the return scale (none: automatic, ucb-c-scale times "
        "the spread chosen by ucb-c-mode)",
    )
    ucb_c_scale: float | None = _opt(
        None,
        "factor of the automatic exploration constant (none: 0.2 with prior visits on, else 1)",
    )
    ucb_c_mode: str = _opt(
        "reward",
        "what the automatic constant scales: reward (largest minus smallest one-step reward "
        "seen), return (standard deviation of the root returns), value (spread of the MDP "
        "table's values)",
        UCB_MODES,
    )
    rollout: str = _opt(
        "mdp",
        "leaf value: random (uniform over all actions), random-legal (uniform over the "
        "state's legal actions), mdp (the fully observable MDP value from the model; "
        "random-legal beyond mdp-max-states)",
        ROLLOUTS,
    )
    candidates: str = _opt(
        "union",
        "actions a node considers: union (legal in some state that reached it, so "
        "hidden-state illegality is priced), state (legal in the simulated state), all",
        CANDIDATES,
    )
    max_nodes: int = _opt(1 << 19, "tree capacity in nodes (a full tree keeps rolling out)")
    max_edges: int | None = _opt(
        None, "tree capacity in (node, action) pairs (none: 4 x max-nodes)"
    )
    root_particles: int = _opt(
        0,
        "top the search sample up to this many exact posterior samples, found by replaying "
        "the action/observation history from fresh initial states (0: off)",
    )
    reuse_tree: bool = _opt(True, "keep the subtree under the executed step")
    prior_visits: int | None = _opt(
        None,
        "virtual visits of a new edge at the model's value for it (MDP Q, or one probe "
        "step's reward); 0: off; none: 0 with the MDP table, 10 without",
    )
    prior_states: int = _opt(
        1,
        "simulated states a node's priors average (1: the state that created it; more: the "
        "node's belief, QMDP-like)",
    )
    mdp_leaf: str = _opt(
        "value",
        "with rollout mdp: value (the leaf state's table value), blind (the table policy of "
        "another particle, acted out in the leaf state), rollout (random-legal leaves, table "
        "kept for the priors)",
        MDP_LEAVES,
    )
    rollout_noop_redraws: int = _opt(
        8,
        "rollouts: redraws of an action that returns to a visited state at no gain (0: plain "
        "uniform rollouts)",
    )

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
            msg = f"pomcp config: {name}={value!r}; expected {expected}"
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
        if self.prior_visits is not None and self.prior_visits < 0:
            raise bad("prior_visits", "an int >= 0 (0: off) or None (auto)")
        if self.prior_states < 1:
            raise bad("prior_states", "an int >= 1 (1: the state that created the node)")
        if self.rollout_noop_redraws < 0:
            raise bad("rollout_noop_redraws", "an int >= 0 (0: off)")


@dataclass(frozen=True)
class SolverConfig:
    """Planner settings; every field maps one for one onto a CLI flag, whose text is the
    field's ``help`` metadata. The fields here are shared by every planner (budget, depth,
    belief size, MDP table size, legal-action cache, threads, seed, risk bound); ``pomcp``
    holds POMCP's own (``PomcpConfig``) and ``despot`` AR-DESPOT's (``DespotConfig``), whose
    flags keep their names (``--ucb-c``, ``--despot-lam``). A planner reads only its own
    part, so e.g. ``pomcp`` does not change DESPOT's decisions."""

    max_depth: int | None = _opt(None, "search depth in steps (none: the model's horizon)")
    particles: int = _opt(80, "belief particles the execution loop keeps")
    root_replay_tries: int = _opt(
        20_000,
        "most history replays spent finding exact posterior samples (POMCP's root-particles, "
        "DESPOT's exact-scenarios)",
    )
    time_per_move: float | None = _opt(None, "seconds of search per decision")
    budget_clock: str = _opt(
        "wall",
        "what a seconds budget counts: wall (what a robot waits) or cpu (the planning "
        "thread's CPU time, fair on a shared machine)",
        ("wall", "cpu"),
    )
    sims_per_move: int | None = _opt(
        None, "simulations (POMCP) or trials (DESPOT) per decision; alone, plans are deterministic"
    )
    fallback: str = _opt(
        "raise", "when no root action was simulated: raise, or the name of a safe action"
    )
    legal_tries: int | None = _opt(
        None,
        "rejection draws of a random legal action before the cached enumeration (none: by "
        "the legal fraction of sampled states)",
    )
    legal_cache: int = _opt(1 << 16, "states whose legal-action sets are cached (power of two)")
    mdp_max_states: int = _opt(
        1 << 15, "most reachable states enumerated for the MDP table (more: table off)"
    )
    mdp_samples: int = _opt(16, "draws per (state, legal action) estimating the MDP table")
    max_invalid_risk: float | None = _opt(
        None,
        "never execute an action whose probability of being invalid (its preconditions "
        "unmet) under the belief exceeds this; when none qualifies, the least risky one, "
        "logged as a fallback (none: no bound)",
    )
    threads: int = _opt(
        1, "root-parallel workers, each with its own tree and random stream (POMCP, DESPOT)"
    )
    pomcp: PomcpConfig = field(
        default_factory=lambda: PomcpConfig(), metadata={"help": "POMCP's own settings"}
    )
    despot: DespotConfig = field(
        default_factory=lambda: DespotConfig(), metadata={"help": "AR-DESPOT's own settings"}
    )
    seed: int = _opt(0, "the planner's random stream")
    extra: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self) -> None:
        def bad(name: str, expected: str, hint: str | None = None) -> SolverConfigError:
            value = getattr(self, name)
            msg = f"solver config: {name}={value!r}; expected {expected}"
            return SolverConfigError(msg + (f" ({hint})" if hint else ""))

        if self.root_replay_tries < 0:
            raise bad("root_replay_tries", "an int >= 0")
        if self.max_depth is not None and self.max_depth < 1:
            raise bad("max_depth", "an int >= 1 or None (the model's horizon)")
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
        if self.threads < 1:
            raise bad("threads", "an int >= 1")
        if self.legal_cache < 16 or self.legal_cache & (self.legal_cache - 1):
            raise bad("legal_cache", "a power of two >= 16")
        if self.max_invalid_risk is not None and not 0 <= self.max_invalid_risk <= 1:
            raise bad("max_invalid_risk", "a probability in [0, 1] or None (no bound)")
        for name, kind in (("pomcp", PomcpConfig), ("despot", DespotConfig)):
            if not isinstance(getattr(self, name), kind):
                raise bad(name, f"a {kind.__name__}")

    @classmethod
    def setting_names(cls) -> frozenset[str]:
        """The flat setting names ``from_settings`` takes: the shared fields, POMCP's, and
        ``despot`` (a mapping of ``DespotConfig`` fields)."""
        shared = {f.name for f in fields(cls)} - {"pomcp", "extra"}
        return frozenset(shared | {f.name for f in fields(PomcpConfig)})

    def settings(self) -> dict[str, Any]:
        """The flat settings, as episode-log headers and reports show them: the shared
        fields and POMCP's by name, ``despot`` as a dict of its fields."""
        out = asdict(self)
        out.update(out.pop("pomcp"))
        out.pop("extra")
        return out

    @classmethod
    def from_settings(cls, settings: dict[str, Any]) -> SolverConfig:
        """A config from flat settings (a sweep file's): POMCP's field names go into
        ``pomcp``, a ``despot`` mapping becomes a ``DespotConfig``, the rest are the shared
        fields."""
        own = {f.name for f in fields(PomcpConfig)}
        pomcp = {k: v for k, v in settings.items() if k in own}
        rest = {k: v for k, v in settings.items() if k not in own}
        if isinstance(rest.get("despot"), dict):
            rest["despot"] = DespotConfig(**rest["despot"])
        return cls(**rest, pomcp=PomcpConfig(**pomcp))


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
    #: the believed invalid probability of ``action`` (``solvers.risk``; None: not computed)
    invalid_risk: float | None = None
    #: no valued action met ``max_invalid_risk``: ``action`` is the least risky one
    risk_fallback: bool = False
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
        extra += " risk fallback" if self.risk_fallback else ""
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
            "invalid_risk": self.invalid_risk,
            "risk_fallback": self.risk_fallback,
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


def posterior_sample(
    compiled: CompiledLike,
    belief: Any,
    particles: np.ndarray,
    want: int,
    tries: int,
    rng: np.ndarray,
) -> np.ndarray:
    """The belief's particles plus exact posterior samples up to ``want`` states: fresh
    initial states run through the belief's action / observation history, kept iff every
    observation matches (at most ``tries`` replays). The belief itself is not changed; a
    belief without a replayable history gives its particles as they are."""
    from rospomdp.belief.particles import replay_fill

    history = getattr(belief, "history", None)
    n = particles.shape[0]
    if want <= n or history is None or not getattr(belief, "replayable", False) or tries == 0:
        return particles
    out = np.empty((want, particles.shape[1]), np.int64)
    out[:n] = particles
    acts = np.array([a for a, _ in history], np.int64)
    obss = np.array([o for _, o in history], np.int64)
    k, _tries = replay_fill(compiled.step, compiled.init, acts, obss, out, n, want, int(tries), rng)
    return out[: int(k)]


PlannerFactory = Callable[[CompiledLike, SolverConfig], Planner]
_REGISTRY: dict[str, PlannerFactory] = {}
#: Built-in planners by the module that registers them, imported on first use: importing a
#: planner loads numba and its kernels (about a second), which ``--help`` and ``check`` skip.
_BUILTIN = {"pomcp": "rospomdp.solvers.pomcp", "despot": "rospomdp.solvers.despot"}
#: the planner ``run``/``eval`` use without ``--solver`` (``cli/plan.py``): AR-DESPOT,
#: which reaches ARMadillo's goal in 100/100 episodes per world at 2,500 trials per decision
#: where POMCP wanders to the step limit in 5 and 17 (``benchmarks/results/README.md``)
DEFAULT_PLANNER = "despot"


def register_planner(name: str, factory: PlannerFactory) -> None:
    """Make a planner available to ``make_planner`` (and the CLI) under ``name``."""
    _REGISTRY[name] = factory


def available_planners() -> tuple[str, ...]:
    """The planner names ``make_planner`` accepts (built-in ones without importing them)."""
    return tuple(sorted(set(_REGISTRY) | set(_BUILTIN)))


def make_planner(name: str, compiled: CompiledLike, config: SolverConfig | None = None) -> Planner:
    """Build the planner registered as ``name`` for ``compiled``."""
    if name not in _REGISTRY and name in _BUILTIN:
        import importlib

        importlib.import_module(_BUILTIN[name])
    if name not in _REGISTRY:
        hint = did_you_mean(name, _REGISTRY)
        msg = f"unknown planner {name!r}; expected one of {list(available_planners())}"
        raise SolverConfigError(msg + (f" ({hint})" if hint else ""))
    return _REGISTRY[name](compiled, config or SolverConfig())
