"""The plan -> act -> observe -> update loop, shared by the simulated world and the robot.

Each step: the planner searches from the particle belief, the executor runs the chosen action,
the observation symbol it reports is mapped to the model's observation id, the belief is
conditioned on it (re-seeded from the model if nothing explains it), and the step is written
to the episode log before the next decision. The episode ends when the world reports the goal,
when the belief says the goal holds with probability >= ``goal_belief`` (a real robot reports
no goal), at the step limit, or when the executor cannot go on.

Randomness: step ``t`` plans with stream ``(seed, 2t)`` and updates the belief with stream
``(seed, 2t + 1)``, so the same seed replays the same episode, and ``resume`` rebuilds exactly
the belief the interrupted run had.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from rospomdp.belief import BeliefDepletedError, ParticleBelief
from rospomdp.compile.rng import seed_stream
from rospomdp.errors import RospomdpError
from rospomdp.execution.executor import ActionCall, Executor, Outcome, monitor_events
from rospomdp.execution.log import LOG_VERSION, EpisodeLog, EpisodeLogError, monitor_record
from rospomdp.model.interpreter import array_to_state, holds

log = logging.getLogger(__name__)

#: executor statuses worth retrying the same action for: ``unavailable`` means the skill was
#: not called (its service is not advertised, the dispatcher could not be reached). A
#: ``timeout`` is not among them: the skill may still be running on the robot, and running it
#: again could do it twice. Anything else that is not "ok" stops the episode with the reason.
RETRY_STATUSES = ("unavailable",)


@dataclass(frozen=True)
class EpisodeConfig:
    """How one episode runs (planner settings live in ``SolverConfig``).

    * ``max_steps``: the step limit (None: the model's ``episode_steps``, else its horizon —
      RDDL horizons are episode lengths; PLP models set 100, their horizon is a planning depth).
    * ``goal_belief``: stop when P(goal) under the belief reaches this (None: only when the
      world reports it).
    * ``retries``: how often an ``unavailable`` action (not run) is retried before stopping.
    * ``depth_to_go``: limit the search depth to the steps left before ``max_steps``.
    * ``log_root``: how many of the root's most visited actions each step's log records, for
      the report's view of a decision (0: every action the root considered; default 5, so
      logs stay small).
    * ``record_search``: also log each decision's search tree, the ``record_search`` most
      visited branches per node down to ``record_depth`` action levels
      (``solvers.tree_export``; 0, the default: only the root's actions).
    """

    seed: int = 0
    particles: int = 80
    max_steps: int | None = None
    goal_belief: float | None = 0.99
    retries: int = 2
    depth_to_go: bool = False
    log_root: int = 5
    record_search: int = 0
    record_depth: int = 3


@dataclass
class StepRecord:
    t: int
    action: str
    observation: str | None
    reward: float | None
    status: str
    planning: dict[str, Any]
    belief: dict[str, float]
    duration: float
    detail: str = ""


@dataclass
class EpisodeResult:
    steps: int
    total_reward: float
    discounted_return: float
    reached_goal: bool
    reason: str
    records: list[StepRecord] = field(default_factory=list)
    planning_times: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("records")
        return d


class EpisodeObserver(Protocol):
    """Watches an episode as it runs, e.g. ``rospomdp.ros.topics.TopicPublisher`` (ROS topics).
    Called on the loop's thread; an observer handles its own errors."""

    def on_record(self, record: dict[str, Any]) -> None:
        """Every episode-log record (header, step, event, end), once it is logged."""

    def on_belief(self, t: int, marginals: dict[str, float], goal: float | None) -> None:
        """The belief before decision ``t`` (and after the last step): P(true) of every ground
        state fluent, and P(goal) (None without a goal)."""

    def on_action(self, t: int, action: str) -> None:
        """The action chosen for step ``t``, before it is executed."""


class EpisodeError(RospomdpError):
    """The episode could not start or continue (bad resume log, no compiled model…)."""


def watched_fluents(compiled: Any, belief: ParticleBelief, limit: int = 8) -> list[int]:
    """State slots worth showing: those uncertain in the initial belief (e.g. where the can is)."""
    p = belief.marginals()
    idx = [int(i) for i in np.flatnonzero((p > 0) & (p < 1))]
    return idx[:limit]


class Episode:
    """One episode's state: belief, planner, executor, log; ``run`` drives it to the end."""

    def __init__(
        self,
        compiled: Any,
        planner: Any,
        executor: Executor,
        config: EpisodeConfig,
        episode_log: EpisodeLog | None = None,
        budget: Any = None,
        on_step: Callable[[StepRecord], None] | None = None,
        header_extra: dict[str, Any] | None = None,
        observer: EpisodeObserver | None = None,
    ):
        self.c = compiled
        self.model = compiled.model
        self.planner = planner
        self.executor = executor
        self.config = config
        self.log = episode_log or EpisodeLog(None)
        self.budget = budget
        self.on_step = on_step
        self.observer = observer
        if observer is not None:
            self.log.listeners.append(observer.on_record)
        self.header_extra = header_extra or {}
        self.names = tuple(compiled.action_names)
        self.index = {n: i for i, n in enumerate(self.names)}
        g = self.model.grounding
        self.state_names = [g.key_name(self.model, k) for k in g.state.keys]
        self.belief = ParticleBelief.from_initial(
            compiled, config.particles, seed_stream(config.seed, 0xB0)
        )
        self.watch = watched_fluents(compiled, self.belief)
        self.t = 0
        self.total = 0.0
        self.discounted = 0.0
        self.reached = False
        self.result_records: list[StepRecord] = []
        self.planning_times: list[float] = []
        self.max_steps = config.max_steps or self.model.episode_steps or self.model.horizon
        #: an action of the interrupted run that was sent but whose step is not in the log:
        #: (action index, request id); ``run`` asks for its outcome before planning anew
        self.pending: tuple[int, str] | None = None
        #: step -> request ids already used for it (a resumed run must not reuse them)
        self.used_tries: dict[int, int] = {}
        self._tree: dict[str, Any] | None = None  # the last decision's search, if recorded
        self.episode_id = (
            getattr(executor, "episode", None)
            or f"{compiled.model_hash[:8]}-s{config.seed}-{int(time.time() * 1000):x}"
        )

    # ---- helpers ---------------------------------------------------------------------------
    def header(self) -> dict[str, Any]:
        return {
            "type": "header",
            "version": LOG_VERSION,
            "episode": self.episode_id,
            "model": self.model.name,
            "model_hash": self.c.model_hash,
            "config": _config_dict(self.config),
            "solver": _solver_dict(self.planner),
            "time": time.time(),
            **self.header_extra,
        }

    def belief_summary(self) -> dict[str, float]:
        p = self.belief.marginals()
        out = {self.state_names[i]: round(float(p[i]), 4) for i in self.watch}
        gp = self.goal_probability()
        if gp is not None:
            out["P(goal)"] = round(gp, 4)
        return out

    def goal_probability(self) -> float | None:
        goal = self.model.goal
        if goal is None:
            return None
        worlds = self.belief.worlds(top=None)
        return float(
            sum(
                w
                for row, w in worlds
                if holds(self.model, goal.condition, array_to_state(self.model, row))
            )
        )

    def _observe_belief(self) -> None:
        if self.observer is not None:
            marginals = self.belief.marginal_table(self.state_names)
            self.observer.on_belief(self.t, marginals, self.goal_probability())

    def _condition(self, a: int, obs_id: int | None) -> None:
        """Update the belief on (a, obs); re-seed from the model if nothing explains it."""
        rng = seed_stream(self.config.seed, 2 * self.t + 1)
        if obs_id is None:  # unknown observation: propagate through the action unconditioned
            out = np.empty_like(self.belief.particles)
            for i, row in enumerate(self.belief.particles):
                self.c.step(np.ascontiguousarray(row), a, out[i], rng)
            self.belief = ParticleBelief(self.c, out, self.belief.n_target)
            return
        try:
            self.belief.update(a, obs_id, rng)
        except BeliefDepletedError as e:
            log.warning("%s; re-seeding the belief from the model", e)
            self.log.write(
                {"type": "event", "t": self.t, "event": "belief_reseeded", "detail": str(e)}
            )
            self.belief = ParticleBelief.from_initial(self.c, self.config.particles, rng)

    def _sent(self, call: ActionCall, rid: str) -> None:
        """Logged (fsynced) before the request goes out: a resumed run knows it may have run."""
        self.log.write(
            {"type": "event", "t": self.t, "event": "sent", "action": call.name, "request_id": rid}
        )

    def _execute(self, call: ActionCall, request_id: str | None = None) -> Outcome:
        set_step = getattr(self.executor, "set_step", None)
        if set_step is not None:  # request ids tied to the step: a resumed run is not re-executed
            set_step(self.t, self.used_tries.get(self.t, 0))
        if hasattr(self.executor, "on_send"):
            self.executor.on_send = self._sent  # type: ignore[attr-defined]
        if request_id is not None and hasattr(self.executor, "on_send"):
            # the interrupted run's request: ask the dispatcher for its outcome
            outcome = self.executor.execute(call, request_id=request_id)  # type: ignore[call-arg]
        else:
            outcome = self.executor.execute(call)
        tries = 0
        while outcome.status in RETRY_STATUSES and tries < self.config.retries:
            tries += 1
            self.log.write(
                {
                    "type": "event",
                    "t": self.t,
                    "event": "retry",
                    "action": call.name,
                    "status": outcome.status,
                    "detail": outcome.detail,
                }
            )
            outcome = self.executor.execute(call)
        return outcome

    def _obs_id(self, a: int, outcome: Outcome) -> tuple[int | None, str]:
        if "obs_id" in outcome.extra:  # a simulated world knows the id itself
            return int(outcome.extra["obs_id"]), ""
        try:
            return int(self.c.obs_id(a, outcome.observation)), ""
        except (KeyError, ValueError, RospomdpError) as e:
            try:
                allowed = ", ".join(self.c.observation_symbols(a))
            except RospomdpError:  # hashed observation ids cannot be listed
                allowed = "the model's observation symbols"
            return None, (
                f"unknown observation {outcome.observation!r} (expected one of {allowed}): {e}"
            )

    def _search_tree(self) -> dict[str, Any] | None:
        """The decision's top branches from the planner's ``search_tree`` hook, if asked."""
        hook = getattr(self.planner, "search_tree", None)
        if self.config.record_search <= 0 or hook is None:
            return None
        return hook(self.config.record_search, max(1, self.config.record_depth))  # type: ignore[no-any-return]

    def _record(self, a: int, outcome: Outcome, info: Any, detail: str) -> StepRecord:
        planning = info.to_dict(top=self.config.log_root or None) if info is not None else {}
        tree, self._tree = self._tree, None
        if tree is not None and info is not None:
            planning["search"] = tree
        rec = StepRecord(
            self.t,
            self.names[a],
            outcome.observation,
            outcome.reward,
            outcome.status,
            planning,
            self.belief_summary(),
            outcome.duration,
            detail or outcome.detail,
        )
        extra = {k: v for k, v in outcome.extra.items() if k == "world_state"}
        self.log.write({"type": "step", **asdict(rec), **extra})
        for ev in monitor_events(outcome):  # the dispatcher's runtime/progress monitors
            log.warning("step %d: %s: %s", self.t, ev["event"], ev.get("detail", ""))
            self.log.write(monitor_record(self.t, self.names[a], ev))
        self.result_records.append(rec)
        if self.on_step is not None:
            self.on_step(rec)
        return rec

    def _apply(self, a: int, outcome: Outcome) -> str:
        """Fold an executed step into the belief and the totals; returns a detail string."""
        obs_id, detail = self._obs_id(a, outcome)
        if outcome.reward is not None:
            self.total += outcome.reward
            self.discounted += outcome.reward * self.model.discount**self.t
        if obs_id is not None:
            self.planner.update(a, obs_id)
        else:
            self.planner.reset()
        self._condition(a, obs_id)
        if outcome.done:
            self.reached = True
        return detail

    # ---- the loop ----------------------------------------------------------------------
    def run(self) -> EpisodeResult:
        if not self.log.records:
            self.log.write(self.header())
        reason = "step limit"
        while self.t < self.max_steps:
            if hasattr(self.planner, "rng"):
                self.planner.rng = seed_stream(self.config.seed, 2 * self.t)
            depth = (self.max_steps - self.t) if self.config.depth_to_go else None
            self._observe_belief()
            rid = None
            if self.pending is not None:  # sent before the interruption: never planned anew
                (a, rid), info = self.pending, None
                self.pending = None
                log.info("step %d: asking for the outcome of %s (request %s)", self.t,
                         self.names[a], rid)  # fmt: skip
            else:
                t0 = time.perf_counter()
                a, info = self.planner.plan(self.belief, self.budget, depth=depth)
                self.planning_times.append(time.perf_counter() - t0)
                self._tree = self._search_tree()  # before update() re-roots the tree
                if getattr(info, "risk_fallback", False):  # solvers.risk: no action met the bound
                    self.log.write({"type": "event", "t": self.t, "event": "risk_fallback",
                                    "action": self.names[a], "invalid_risk": info.invalid_risk})  # fmt: skip
            if self.observer is not None:
                self.observer.on_action(self.t, self.names[a])
            outcome = self._execute(ActionCall(*_split(self.c, a)), rid)
            if outcome.status != "ok":
                self._record(a, outcome, info, "")
                reason = f"executor: {outcome.status}: {outcome.detail}"
                break
            detail = self._apply(a, outcome)
            self._record(a, outcome, info, detail)
            self.t += 1
            if self.reached:
                reason = "goal reached"
                break
            if (
                self.model.goal is not None
                and self.config.goal_belief is not None
                and outcome.done is None
            ):
                gp = self.goal_probability()
                if gp is not None and gp >= self.config.goal_belief:
                    self.reached = True
                    reason = f"goal believed (P={gp:.3f})"
                    break
        self._observe_belief()
        result = EpisodeResult(
            self.t,
            self.total,
            self.discounted,
            self.reached,
            reason,
            self.result_records,
            self.planning_times,
        )
        self.log.write({"type": "end", **result.as_dict()})
        return result

    def replay(self, records: list[dict[str, Any]]) -> None:
        """Re-apply the logged steps of an interrupted episode (``run --resume``).

        An action the interrupted run *sent* whose step is not logged as ok becomes
        ``pending``: ``run`` asks the dispatcher for its outcome under the same request id
        instead of planning anew (whatever the planner settings now). Where that cannot be
        asked (legacy mode), or the dispatcher does not know, an ``operator_outcome`` event
        (``run --resume LOG --outcome SYMBOL|none``, written after checking the robot)
        settles it: the observation the robot made, or ``none``: it did not run.
        """
        header = records[0]
        if header.get("model_hash") != self.c.model_hash:
            raise EpisodeLogError(
                f"the log was written for model {header.get('model')!r} "
                f"(hash {header.get('model_hash')}), not this one ({self.c.model_hash})"
            )
        sent: dict[int, tuple[str, str]] = {}  # t -> (action, request id), last one sent
        operator: dict[int, str | None] = {}  # t -> what the operator says the robot observed
        for r in records[1:]:
            if r.get("type") == "end":
                if str(r.get("reason", "")).startswith("executor:"):
                    continue  # stopped by an executor fault: resumable once it is fixed
                raise EpisodeLogError(
                    f"that episode already ended ({r.get('reason')}); nothing to resume"
                )
            if r.get("type") == "event" and r.get("event") == "sent":
                sent[int(r["t"])] = (str(r["action"]), str(r["request_id"]))
                self.used_tries[int(r["t"])] = self.used_tries.get(int(r["t"]), 0) + 1
            if r.get("type") == "event" and r.get("event") == "operator_outcome":
                operator[int(r["t"])] = r.get("observation")
            if r.get("type") != "step" or r.get("status") != "ok":
                continue
            a = self.index.get(r["action"])
            if a is None:
                raise EpisodeLogError(f"step {r['t']}: unknown action {r['action']!r}")
            outcome = Outcome(
                r["observation"], r.get("duration", 0.0), "ok", reward=r.get("reward"), done=None
            )
            self._apply(a, outcome)
            self.planner.reset()
            self.t += 1
        self.log.records.extend(records)
        if self.t in sent:
            name, rid = sent[self.t]
            a = self.index.get(name)
            if a is None:
                raise EpisodeLogError(f"step {self.t}: unknown sent action {name!r}")
            self.pending = (a, rid)
            if self.t in operator:
                self._settle_by_operator(a, operator[self.t])
            elif not getattr(self.executor, "can_ask_again", True):
                raise EpisodeLogError(
                    f"step {self.t}: {name} was sent but its outcome is not in the log, and "
                    "the legacy protocol cannot ask for it again without running it twice. "
                    "Check on the robot whether it ran, then resume with --outcome SYMBOL "
                    f"(what it observed: {', '.join(self._symbols(a))}) or --outcome none "
                    "(it did not run)"
                )
        self.log.write(
            {
                "type": "event",
                "t": self.t,
                "event": "resumed",
                **({"pending": self.names[self.pending[0]], "request_id": self.pending[1]}
                   if self.pending else {}),
            }
        )  # fmt: skip

    def _symbols(self, a: int) -> list[str]:
        try:
            return [*self.c.observation_symbols(a), "invalid"]
        except RospomdpError:
            return ["the model's observation symbols"]

    def _settle_by_operator(self, a: int, observation: str | None) -> None:
        """Apply what the operator found on the robot for the pending action."""
        assert self.pending is not None
        rid = self.pending[1]
        self.pending = None
        if observation is None or observation == "none":
            log.info("step %d: the operator says %s did not run", self.t, self.names[a])
            return
        outcome = Outcome(observation, 0.0, "ok", detail=f"reported by the operator ({rid})")
        obs_id, detail = self._obs_id(a, outcome)
        if obs_id is None:
            raise EpisodeLogError(f"--outcome {observation!r} for {self.names[a]}: {detail}")
        self._apply(a, outcome)
        self._record(a, outcome, None, "")
        self.t += 1


def _config_dict(config: EpisodeConfig) -> dict[str, Any]:
    """The header's episode config; the search-recording fields only when recording."""
    d = asdict(config)
    if config.record_search <= 0:
        d.pop("record_search")
        d.pop("record_depth")
    return d


def _split(compiled: Any, a: int) -> tuple[str, tuple[str, ...]]:
    g = compiled.ground_actions[a]
    return g.schema, tuple(g.arg_names)


def _solver_dict(planner: Any) -> dict[str, Any]:
    cfg = getattr(planner, "config", None)
    if cfg is None:
        return {}
    d = cfg.settings() if hasattr(cfg, "settings") else asdict(cfg)  # SolverConfig: flat
    d.pop("extra", None)
    d["name"] = type(planner).__name__
    return d
