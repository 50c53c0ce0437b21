"""A simulated world: a true state stepped by the compiled model, behind the Executor interface.

The true state is sampled from the initial belief, or fixed to option N of the model's first
initial ``choice`` (``--world N``: the paper's world 1 = can at the corridor, world 2 = can
outside lab 211), or given outright.

The world may follow another model than the planner's (``--world-model TRUE_MODEL``): the
same objects, fluents, actions and observations, other probabilities (``check_compatible``
refuses anything else). ``WorldSpec`` names it; it is a plain dict so that the episode log's
header records it as JSON and ``run --resume`` rebuilds the same world.

Durations: for a PLP model each step takes a duration sampled from the skill's declared
``runtime_given_success`` / ``runtime_given_failure`` (of the true model), reported as the
outcome's duration the way a robot's would be; simulated time, nothing sleeps. Models without
runtimes (RDDL) report the wall time of the step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from rospomdp.compile.rng import seed_stream
from rospomdp.errors import RospomdpError, SourceRef
from rospomdp.execution.executor import ActionCall, Outcome
from rospomdp.model.expr import Bernoulli, Const, Discrete, Expr
from rospomdp.model.interpreter import sample_initial_state, state_to_array
from rospomdp.model.pomdp import InitialBelief, Model


class WorldModelError(RospomdpError):
    """The true-world model does not fit the planner's model."""


def world_model(model: Model, world: int | None) -> Model:
    """The model with its first initial choice fixed to option ``world`` (1-based)."""
    if world is None:
        return model
    choices = model.initial.choices
    if not choices:
        raise RospomdpError(
            "--world needs a model whose initial state has a choice; this one has none"
        )
    options = choices[0].options
    if not 1 <= world <= len(options):
        raise RospomdpError(
            f"--world {world}: the initial choice has {len(options)} option(s), "
            f"pick 1..{len(options)}"
        )
    fixed = replace(choices[0], options=(replace(options[world - 1], weight=1.0),))
    init = InitialBelief(model.initial.facts, (fixed, *choices[1:]), model.initial.bernoulli)
    return replace(model, initial=init)


def world_labels(model: Model) -> list[str]:
    """A short label for each option of the first initial choice (for summaries)."""
    if not model.initial.choices:
        return []
    out = []
    for i, opt in enumerate(model.initial.choices[0].options, 1):
        facts = ", ".join(f"{a.fluent}({','.join(a.args)})" for a in opt.assignments if a.value)
        out.append(opt.label or f"world {i}: {facts} (p={opt.weight:g})")
    return out


# ---- worlds that differ from the model ----------------------------------------------------
class WorldSpec(dict):
    """Which true world to simulate: ``option`` (``--world N`` or None) and ``model`` (the
    true model's path, or None for the planner's own model). A dict, so logs hold it as JSON."""

    def __init__(self, option: int | None = None, model: str | None = None):
        super().__init__(option=option, model=model)

    @property
    def option(self) -> int | None:
        return self.get("option")

    @property
    def model(self) -> str | None:
        return self.get("model")

    @staticmethod
    def of(world: int | Mapping[str, Any] | None) -> WorldSpec:
        """A spec from ``run_one``'s ``world``: an option number, a spec (or its JSON), None."""
        if isinstance(world, WorldSpec):
            return world
        if isinstance(world, Mapping):
            return WorldSpec(world.get("option"), world.get("model"))
        return WorldSpec(world, None)


def check_compatible(model: Model, true_model: Model, where: str) -> None:
    """Raise ``WorldModelError`` unless ``true_model`` has ``model``'s objects, fluents,
    actions, observations, rewards and dynamics, differing only in probability values
    (constants inside Bernoulli/Discrete draws, initial-choice weights, Bernoulli facts)."""
    faults: list[str] = []
    if model.types != true_model.types:
        faults.append(f"objects/types differ ({_first_diff(model.types, true_model.types)})")
    for name in sorted(set(model.fluents) | set(true_model.fluents)):
        a, b = model.fluents.get(name), true_model.fluents.get(name)
        if a is None or b is None:
            faults.append(f"fluent '{name}' is in only one of the two models")
            continue
        for f in fields(a):
            if f.name in ("cpf", "src"):
                continue
            if getattr(a, f.name) != getattr(b, f.name):
                faults.append(f"fluent '{name}': {f.name} differs")
        ea, eb = (a.cpf.expr if a.cpf else None), (b.cpf.expr if b.cpf else None)
        if (ea is None) != (eb is None) or (
            ea is not None and eb is not None and not same_shape(ea, eb)
        ):
            faults.append(f"fluent '{name}': its CPF differs beyond probability values")
    if set(model.actions) != set(true_model.actions):
        faults.append(f"actions differ: {sorted(set(model.actions) ^ set(true_model.actions))}")
    else:
        for name, act in model.actions.items():
            other = true_model.actions[name]
            if (act.params, act.precondition, act.observes) != (
                other.params,
                other.precondition,
                other.observes,
            ):
                faults.append(f"action '{name}': parameters, precondition or observations differ")
    for what in ("reward", "goal", "terminal", "invalid_penalty", "nonfluent_values"):
        if getattr(model, what) != getattr(true_model, what):
            faults.append(f"{what} differs")
    ia, ib = model.initial, true_model.initial
    shape_a = (ia.facts, [[o.assignments for o in c.options] for c in ia.choices])
    shape_b = (ib.facts, [[o.assignments for o in c.options] for c in ib.choices])
    if shape_a != shape_b or [(b.fluent, b.args) for b in ia.bernoulli] != [
        (b.fluent, b.args) for b in ib.bernoulli
    ]:
        faults.append("the initial state differs beyond its probabilities")
    if faults:
        raise WorldModelError(
            f"{where}: the true-world model must have the same objects, fluents, actions and "
            f"dynamics as the planner's model, with other probabilities only: "
            + "; ".join(faults[:6])
            + (f" (and {len(faults) - 6} more)" if len(faults) > 6 else "")
        )


def same_shape(a: Expr, b: Expr, in_prob: bool = False) -> bool:
    """Equal expressions, except that constants in a draw's probability may differ."""
    if isinstance(a, Const) and isinstance(b, Const) and in_prob:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, Bernoulli):
        assert isinstance(b, Bernoulli)
        return same_shape(a.p, b.p, True)
    if isinstance(a, Discrete):
        assert isinstance(b, Discrete)
        return len(a.outcomes) == len(b.outcomes) and all(
            va == vb and same_shape(pa, pb, True)
            for (va, pa), (vb, pb) in zip(a.outcomes, b.outcomes, strict=True)
        )
    ca, cb = a.children(), b.children()
    if not ca:
        return a == b
    if len(ca) != len(cb):
        return False
    if _node_fields(a) != _node_fields(b):
        return False
    return all(same_shape(x, y, in_prob) for x, y in zip(ca, cb, strict=True))


def _node_fields(e: Expr) -> tuple:
    """A node's own (non-child) fields: operator, names, variables."""
    out = []
    for f in fields(e):  # type: ignore[arg-type]
        v = getattr(e, f.name)
        if f.name == "src" or isinstance(v, Expr):
            continue
        if isinstance(v, tuple) and v and all(isinstance(x, Expr) for x in v):
            continue
        out.append((f.name, v))
    return tuple(out)


def _first_diff(a: dict, b: dict) -> str:
    for k in sorted(set(a) | set(b)):
        if a.get(k) != b.get(k):
            return f"'{k}'"
    return "?"


@lru_cache(maxsize=8)
def load_true_world(path: str, invalid_penalty: float, stamp: tuple) -> Any:
    """The compiled true-world model at ``path``, cached per process by its files' ``stamp``
    so that each episode does not read it again."""
    from rospomdp.execution.session import compile_path

    return compile_path(path, invalid_penalty)


def _stamp(path: str) -> tuple:
    p = Path(path)
    files = sorted(p.iterdir()) if p.is_dir() else [p]
    return tuple((f.name, f.stat().st_mtime_ns, f.stat().st_size) for f in files if f.is_file())


def true_world_for(compiled: Any, path: str) -> Any:
    """Load, check and compile the true-world model for ``compiled``'s planner model."""
    if not Path(path).exists():
        raise WorldModelError(f"{path}: --world-model: no such file or folder")
    true = load_true_world(str(path), compiled.model.invalid_penalty, _stamp(str(path)))
    _checked(str(path), compiled.model_hash, true.model_hash, compiled, true)
    return true


_CHECKED: set[tuple[str, str, str]] = set()


def _checked(path: str, h1: str, h2: str, compiled: Any, true: Any) -> None:
    key = (path, h1, h2)
    if key in _CHECKED:
        return
    check_compatible(compiled.model, true.model, path)
    if list(compiled.action_names) != list(true.action_names):
        raise WorldModelError(f"{path}: the ground actions differ from the planner's model")
    for a in range(len(compiled.action_names)):
        try:
            same = compiled.observation_symbols(a) == true.observation_symbols(a)
        except RospomdpError:
            same = True  # hashed observation ids: the layouts were compared above
        if not same:
            raise WorldModelError(
                f"{path}: action {compiled.action_names[a]} observes other symbols"
            )
    _CHECKED.add(key)


class SimulatedWorld:
    """Executes actions by stepping a hidden true state with the compiled (true) model."""

    def __init__(
        self,
        compiled: Any,
        seed: int,
        world: int | Mapping[str, Any] | None = None,
        state: np.ndarray | None = None,
    ):
        spec = WorldSpec.of(world)
        self.spec = spec
        self.true = compiled if spec.model is None else true_world_for(compiled, spec.model)
        self.compiled = self.true
        self.rng = seed_stream(seed, 0x5EED)
        self.time_rng = np.random.default_rng([seed, 0xD0])
        if state is None:
            m = world_model(self.true.model, spec.option)
            state = state_to_array(m, sample_initial_state(m, np.random.default_rng(seed)))
        self.state = np.ascontiguousarray(state, dtype=np.int64)
        self._out = np.empty_like(self.state)
        self.done = False
        self.index = {name: i for i, name in enumerate(self.true.action_names)}
        self.runtimes = runtimes_of_model(self.true.model)
        self.kinds = {
            name: dict(a.meta).get("plp", "") for name, a in self.true.model.actions.items()
        }

    def execute(self, call: ActionCall, timeout: float | None = None) -> Outcome:
        t0 = time.perf_counter()
        a = self.index.get(call.name)
        if a is None:
            return Outcome(None, 0.0, "error", f"unknown action {call.name}")
        obs, reward, done = self.true.step(self.state, a, self._out, self.rng)
        self.state, self._out = self._out, self.state
        self.done = bool(done)
        try:
            symbol = self.true.obs_symbol(a, int(obs))
        except RospomdpError:  # a hashed observation id has no symbol: pass the id itself
            symbol = f"#{int(obs)}"
        duration = self.duration(call.schema, symbol)
        return Outcome(
            symbol,
            time.perf_counter() - t0 if duration is None else duration,
            "ok",
            reward=float(reward),
            done=bool(done),
            extra={"world_state": self.state.tolist(), "obs_id": int(obs)},
        )

    def duration(self, schema: str, symbol: str) -> float | None:
        """A sampled skill duration (0 for an invalid action), or None without runtimes."""
        if not self.runtimes:
            return None
        outcome = outcome_of(self.kinds.get(schema, ""), symbol)
        if outcome is None:
            return 0.0
        rt = self.runtimes.get((schema, outcome))
        if rt is None or rt.fixed_reason:
            return 0.0
        return rt.sample(self.time_rng)

    def close(self) -> None:
        pass


# ---- skill durations --------------------------------------------------------------------
FAMILIES = ("uniform", "normal", "gamma", "exp")
#: the parameter order of each family (the first tag that names each one)
_PARAMS = {
    "uniform": (("lower_bound",), ("upper_bound",)),
    "normal": (("mean",), ("variance",)),
    "gamma": (("k-shape",), ("alpha-shape", "\u0398-scale")),
    "exp": (("lambda-rate", "\u03bb-rate"),),
}


@dataclass(frozen=True)
class Runtime:
    """One runtime distribution of one PLP and outcome (``success`` or ``failure``)."""

    plp: str
    outcome: str
    family: str
    #: (tag, value) in file order, e.g. (("lower_bound", 20.0), ("upper_bound", 40.0))
    params: tuple[tuple[str, float], ...]
    src: SourceRef | None = None
    #: why this distribution cannot be sampled or refitted ("" when it can)
    fixed_reason: str = ""

    def values(self) -> tuple[float, ...]:
        return tuple(v for _, v in self.params)

    def sample(self, rng: np.random.Generator) -> float:
        """One duration in seconds (never negative: a normal draw below 0 is clipped to 0)."""
        v = self.values()
        if self.family == "uniform":
            lo, hi = v
            return float(lo if hi <= lo else rng.uniform(lo, hi))
        if self.family == "normal":
            return max(0.0, float(rng.normal(v[0], math.sqrt(max(v[1], 0.0)))))
        if self.family == "gamma":
            return float(rng.gamma(v[0], v[1]))
        return float(rng.exponential(1.0 / v[0]))


def runtimes_of_docs(docs: list) -> dict[tuple[str, str], Runtime]:
    """``(plp name, "success"|"failure") -> Runtime`` for every Achieve/Observe document."""
    out: dict[tuple[str, str], Runtime] = {}
    for d in docs:
        if getattr(d, "kind", None) not in ("achieve", "observe"):
            continue
        for outcome, dists in (
            ("success", d.runtime_given_success),
            ("failure", d.runtime_given_failure),
        ):
            if not dists:
                continue
            out[(d.name, outcome)] = _runtime(d.name, outcome, dists)
    return out


def _runtime(plp: str, outcome: str, dists: tuple) -> Runtime:
    first = dists[0]
    if len(dists) > 1 or first.cond is not None:
        return Runtime(plp, outcome, first.kind, (), first.src, "conditional distribution")
    if first.kind not in FAMILIES:
        return Runtime(plp, outcome, first.kind, (), first.src, f"family '{first.kind}'")
    given = dict(first.params)
    params: list[tuple[str, float]] = []
    for names in _PARAMS[first.kind]:
        tag = next((n for n in names if n in given), None)
        if tag is None:
            return Runtime(plp, outcome, first.kind, (), first.src, f"no <{names[0]}>")
        try:
            params.append((tag, float(given[tag])))
        except ValueError:
            return Runtime(
                plp, outcome, first.kind, (), first.src, f"<{tag}> is the formula {given[tag]!r}"
            )
    return Runtime(plp, outcome, first.kind, tuple(params), first.src)


@lru_cache(maxsize=16)
def _folder_runtimes(folder: str, stamp: tuple) -> dict[tuple[str, str], Runtime]:
    from rospomdp.io.plp import read_documents

    _env, docs, _notes = read_documents(folder)
    return runtimes_of_docs(docs)


def runtimes_of_model(model: object) -> dict[tuple[str, str], Runtime]:
    """The runtimes of a PLP-built model (read again from its source files; {} for RDDL)."""
    sources = [Path(s) for s in getattr(model, "sources", ()) if str(s).endswith(".xml")]
    if not sources:
        return {}
    folder = sources[0].parent
    stamp = tuple(sorted((s.name, s.stat().st_mtime_ns) for s in sources if s.exists()))
    return _folder_runtimes(str(folder), stamp)


def outcome_of(kind: str, symbol: str | None) -> str | None:
    """Which runtime an observation belongs to: ``success``, ``failure`` or None (invalid)."""
    if symbol is None or symbol == "invalid":
        return None
    if kind == "achieve":
        return "success" if symbol == "success" else "failure"
    return "failure" if symbol == "failure" else "success"


def world_path_label(spec: WorldSpec) -> str:
    """``world 1 of examples/x`` — for summaries."""
    where = f" of {Path(spec.model).name}" if spec.model else ""
    return f"world {spec.option if spec.option is not None else 'sampled'}{where}"
