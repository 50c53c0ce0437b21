"""Calls the ROS service or action of one mapped action, with a hard deadline, and maps the
response (or action result) to an observation symbol.

rospy's ``ServiceProxy.__call__`` has no timeout, so each call runs in its own daemon thread and
the caller waits on a future with ``result(timeout=...)``; a hung handler leaves that thread
blocked but never the dispatcher. An actionlib goal can be stopped: past its deadline, or
when the planner cancels, the caller cancels it (the server preempts it) and reports
``timeout`` / ``cancelled``. Feedback is logged and counted in the result.

Monitoring from the PLP (the mapping's ``monitor`` section): a skill still running past its
``runtime_limit`` (the PLP runtime's high quantile) plus ``RUNTIME_GRACE`` is stopped like a
deadline (an action goal is preempted; a service call is abandoned, the robot's handler runs
on) and reported as ``on_overrun``, the PLP's failure, with a ``runtime_overrun`` event; a
progress-measure topic that stays silent or unchanged for ``STALL_PERIODS`` periods adds a
``stalled`` event. A ``topic`` entry (a Detect skill) waits for a message satisfying its
condition (``constant``: detected) until its timeout (``on_timeout``: not detected).
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, replace
from typing import Any

from rospomdp.ros.mapping import STALL_PERIODS, ActionSpec, Mapping, raw_key
from rospomdp.ros.srvgen import (
    ServiceTypeError,
    action_parts,
    generate_action_modules,
    generate_srv_modules,
    message_class,
    service_class,
)

log = logging.getLogger(__name__)

#: At most this many calls may be stuck in hung handlers before new calls are refused.
MAX_STUCK = 16
#: seconds to wait for an action server to confirm a cancelled goal's end
CANCEL_WAIT = 2.0
#: a skill is stopped once it has run this fraction past its ``runtime_limit``: a skill whose
#: PLP runtime is fixed (uniform 20..20 s) must be able to end at exactly its quantile
RUNTIME_GRACE = 0.25


@dataclass(frozen=True)
class CallResult:
    """What one service call gave: protocol status, observation symbol, detail and raw value."""

    status: str
    observation: str | None
    duration: float
    detail: str = ""
    raw: str | None = None
    #: action calls: feedback messages received, and the last one (its feedback field) as text
    feedback: int = 0
    progress: str | None = None
    #: monitoring events (``runtime_overrun``, ``stalled``), each a JSON object with
    #: ``event``, ``action`` and ``detail``
    events: tuple[dict[str, Any], ...] = ()


class RosCaller:
    """Executes mapped actions as rospy service calls (the node must be initialised already)."""

    def __init__(self, mapping: Mapping, srv_root: str | None = None):
        import rospy

        self._rospy = rospy
        self.mapping = mapping
        root = srv_root
        if mapping.srv_files:
            root = str(generate_srv_modules(mapping.srv_files, srv_root))
        if mapping.action_files:
            generate_action_modules(mapping.action_files, root)
        self._classes: dict[str, Any] = {}
        for spec in mapping.actions.values():  # fail at start-up, not at the first call
            if spec.kind == "action":
                self._classes[spec.srv_type] = action_parts(spec.srv_type)
            elif spec.kind == "topic":
                self._classes[spec.srv_type] = message_class(spec.srv_type)
            else:
                self._classes[spec.srv_type] = service_class(spec.srv_type)
            if spec.progress is not None:
                self._classes[spec.progress.msg_type] = message_class(spec.progress.msg_type)
            self._check_fields(spec)
        self._stuck = 0
        self._lock = threading.Lock()
        #: idle actionlib clients per server name (a SimpleActionClient tracks one goal)
        self._clients: dict[str, list[Any]] = {}

    def _check_fields(self, spec: ActionSpec) -> None:
        cls = self._classes[spec.srv_type]
        if spec.progress is not None and spec.progress.field is not None:
            slots = list(self._classes[spec.progress.msg_type].__slots__)
            if spec.progress.field not in slots:
                raise ServiceTypeError(
                    f"mapping action '{spec.name}': progress field '{spec.progress.field}' is "
                    f"not in {spec.progress.msg_type} (fields: {', '.join(slots) or 'none'})"
                )
        if spec.kind == "topic":
            assert spec.condition is not None
            first = (spec.condition.field or "").split(".")[0]
            if first and first not in cls.__slots__:
                raise ServiceTypeError(
                    f"mapping action '{spec.name}': condition field '{first}' is not in "
                    f"{spec.srv_type} (fields: {', '.join(cls.__slots__) or 'none'})"
                )
            return
        if spec.kind == "action":
            req_slots = list(cls[1].__slots__)
            resp_slots = list(cls[2].__slots__)
            fb_slots = list(cls[3].__slots__)
            if spec.feedback_field is not None and spec.feedback_field not in fb_slots:
                raise ServiceTypeError(
                    f"mapping action '{spec.name}': feedback field '{spec.feedback_field}' is "
                    f"not in {spec.srv_type} (fields: {', '.join(fb_slots) or 'none'})"
                )
        else:
            req_slots = list(cls._request_class.__slots__)
            resp_slots = list(cls._response_class.__slots__)
        for f, _ in spec.request:
            if f not in req_slots:
                raise ServiceTypeError(
                    f"mapping action '{spec.name}': request field '{f}' is not in {spec.srv_type} "
                    f"(fields: {', '.join(req_slots) or 'none'})"
                )
        if spec.response_field is not None and spec.response_field not in resp_slots:
            raise ServiceTypeError(
                f"mapping action '{spec.name}': response field '{spec.response_field}' is not in "
                f"{spec.srv_type} (fields: {', '.join(resp_slots) or 'none'})"
            )

    def call(
        self,
        spec: ActionSpec,
        binding: dict[str, str],
        timeout: float,
        cancel: threading.Event | None = None,
    ) -> CallResult:
        """Wait for the service (``spec.wait``), call it, map the response; never blocks past
        ``timeout`` (plus the wait). ``cancel`` stops an action goal (services cannot stop).
        With a ``runtime_limit`` the call stops there (plus ``RUNTIME_GRACE``) if that is
        sooner, and is reported as ``on_overrun``; a watched progress topic adds its events."""
        cancel = cancel or threading.Event()
        limit = None if spec.runtime_limit is None else spec.runtime_limit * (1 + RUNTIME_GRACE)
        deadline = timeout if limit is None else min(timeout, limit)
        watch = None
        if spec.progress is not None:
            topic = spec.progress_topic(binding)
            assert topic is not None
            cls = self._classes[spec.progress.msg_type]
            watch = ProgressWatch(self._rospy, spec, topic, cls)
        try:
            r = self._call(spec, binding, deadline, cancel)
        finally:
            events = watch.stop() if watch is not None else ()
        if limit is not None and limit < timeout and _timed_out(r):
            detail = (
                f"runtime monitor: {spec.name} still running after {limit:g} s (its PLP runtime's "
                f"high quantile {spec.runtime_limit:g} s + {RUNTIME_GRACE:.0%}): stopped "
                + ("(goal preempted)" if spec.kind == "action" else "(the call is abandoned)")
                + f", reported as {spec.on_overrun!r}"
            )
            log.warning("%s", detail)
            ev = {"event": "runtime_overrun", "action": spec.name, "limit": round(limit, 3),
                  "runtime_limit": spec.runtime_limit, "detail": detail}  # fmt: skip
            r = replace(r, status="ok", observation=spec.on_overrun, detail=detail)
            events = (ev, *events)
        return replace(r, events=tuple(events)) if events else r

    def _call(
        self, spec: ActionSpec, binding: dict[str, str], timeout: float, cancel: threading.Event
    ) -> CallResult:
        if spec.kind == "action":
            return self._call_action(spec, binding, timeout, cancel)
        if spec.kind == "topic":
            return self._call_topic(spec, binding, timeout, cancel)
        rospy = self._rospy
        t0 = time.monotonic()
        name = spec.service_name(binding)
        try:
            rospy.wait_for_service(name, timeout=min(spec.wait, timeout))
        except rospy.ROSException:
            return self._fault(
                spec,
                "unavailable",
                t0,
                f"service {name} is not available (waited {min(spec.wait, timeout):g} s)",
            )
        except rospy.ROSInterruptException:
            return CallResult(
                "stopped", None, time.monotonic() - t0, "the ROS node is shutting down"
            )
        cls = self._classes[spec.srv_type]
        fields = spec.request_fields(binding)
        with self._lock:
            if self._stuck >= MAX_STUCK:
                return CallResult(
                    "unavailable",
                    None,
                    0.0,
                    f"{self._stuck} service calls are stuck in hung handlers",
                )
            self._stuck += 1
        fut: Future = Future()

        def work() -> None:
            try:
                proxy = rospy.ServiceProxy(name, cls)
                fut.set_result(proxy(**fields))
            except BaseException as e:
                fut.set_exception(e)
            finally:
                with self._lock:
                    self._stuck -= 1

        threading.Thread(target=work, name=f"call{name}", daemon=True).start()
        left = max(0.01, timeout - (time.monotonic() - t0))
        try:
            resp = fut.result(timeout=left)
        except FutureTimeout:
            return self._fault(
                spec, "timeout", t0, f"service {name} did not answer within {timeout:g} s"
            )
        except rospy.ServiceException as e:
            return self._fault(spec, "error", t0, f"service {name} failed: {e}")
        except (TypeError, ValueError, AttributeError) as e:
            return self._fault(spec, "error", t0, f"request for {name} could not be built: {e}")
        except Exception as e:
            return self._fault(
                spec, "error", t0, f"service {name} call raised {type(e).__name__}: {e}"
            )
        return self.map_response(spec, resp, time.monotonic() - t0, name)

    def _call_action(
        self, spec: ActionSpec, binding: dict[str, str], timeout: float, cancel: threading.Event
    ) -> CallResult:
        """Send the goal, log its feedback, wait for the result until ``timeout`` or ``cancel``;
        a goal not finished by then is cancelled (preempted) and reported so."""
        import actionlib
        from actionlib_msgs.msg import GoalStatus

        rospy = self._rospy
        t0 = time.monotonic()
        name = spec.service_name(binding)
        action_cls, goal_cls, _, _ = self._classes[spec.srv_type]
        with self._lock:
            idle = self._clients.setdefault(name, [])
            client = idle.pop() if idle else None
        if client is None:
            client = actionlib.SimpleActionClient(name, action_cls)
        wait = min(spec.wait, timeout)
        try:
            if not client.wait_for_server(rospy.Duration.from_sec(wait)):
                return self._fault(
                    spec,
                    "unavailable",
                    t0,
                    f"action server {name} is not available (waited {wait:g} s)",
                )
        except rospy.ROSInterruptException:
            return CallResult(
                "stopped", None, time.monotonic() - t0, "the ROS node is shutting down"
            )
        try:
            goal = goal_cls(**spec.request_fields(binding))
        except (TypeError, ValueError, AttributeError) as e:
            return self._fault(spec, "error", t0, f"goal for {name} could not be built: {e}")
        seen = CallResult("ok", None, 0.0)  # feedback count and last progress, as they arrive
        done = threading.Event()

        def on_feedback(fb: Any) -> None:
            nonlocal seen
            v = getattr(fb, spec.feedback_field) if spec.feedback_field else fb
            seen = replace(seen, feedback=seen.feedback + 1, progress=raw_key(v)[:200])
            log.info(
                "%s %s: feedback %d: %s", spec.name, name, seen.feedback,
                (seen.progress or "").replace("\n", " "),
            )  # fmt: skip

        try:
            client.send_goal(goal, done_cb=lambda *_: done.set(), feedback_cb=on_feedback)
        except Exception as e:
            return self._fault(spec, "error", t0, f"goal for {name} could not be sent: {e}")
        deadline = t0 + timeout
        while not done.is_set() and not cancel.is_set() and time.monotonic() < deadline:
            done.wait(min(0.05, max(0.0, deadline - time.monotonic())))

        def with_feedback(r: CallResult) -> CallResult:
            return replace(r, feedback=seen.feedback, progress=seen.progress)

        if not done.is_set():
            why = (
                "cancelled by the planner" if cancel.is_set() else f"not done within {timeout:g} s"
            )
            client.cancel_goal()
            ended = done.wait(CANCEL_WAIT)
            state = client.get_state()
            preempted = ended and state in (GoalStatus.PREEMPTED, GoalStatus.RECALLED)
            detail = f"action {name} {why}: goal cancelled" + (
                " (preempted)" if preempted else f" (server state {state} after cancel)"
            )
            if ended:
                with self._lock:
                    self._clients[name].append(client)
            if cancel.is_set():
                log.warning("%s: %s", spec.name, detail)
                return with_feedback(CallResult("cancelled", None, time.monotonic() - t0, detail))
            return with_feedback(self._fault(spec, "timeout", t0, detail))
        with self._lock:
            self._clients[name].append(client)
        state = client.get_state()
        res = client.get_result()
        duration = time.monotonic() - t0
        if state not in (GoalStatus.SUCCEEDED, GoalStatus.ABORTED) or res is None:
            text = client.get_goal_status_text()
            r = self._fault(
                spec, "error", t0, f"action {name} ended in state {state} without a result: {text}"
            )
        else:  # an aborted goal with a result is the skill's own failure report
            r = self.map_response(spec, res, duration, name)
        return with_feedback(r)

    def _call_topic(
        self, spec: ActionSpec, binding: dict[str, str], timeout: float, cancel: threading.Event
    ) -> CallResult:
        """A topic-backed (Detect) skill: subscribe, and wait until a message satisfies the
        condition (``constant``, detected) or ``timeout`` passes (``on_timeout``)."""
        assert spec.condition is not None
        cond = spec.condition
        t0 = time.monotonic()
        name = spec.service_name(binding)
        got = threading.Event()
        seen: list[Any] = []  # [messages received, the matching message]

        def on_message(msg: Any) -> None:
            seen.append(None)
            if not got.is_set() and cond.holds(msg):
                seen[0] = msg
                got.set()

        sub = self._rospy.Subscriber(name, self._classes[spec.srv_type], on_message)
        try:
            end = t0 + timeout
            while not got.is_set() and not cancel.is_set() and time.monotonic() < end:
                got.wait(min(0.05, max(0.0, end - time.monotonic())))
        finally:
            sub.unregister()
        if got.is_set():
            raw = raw_key(cond.value(seen[0]))[:200]
            return CallResult("ok", spec.constant, time.monotonic() - t0, "", raw)
        if cancel.is_set():
            return CallResult("cancelled", None, time.monotonic() - t0, f"waiting on {name} "
                              "cancelled by the planner")  # fmt: skip
        return self._fault(
            spec, "timeout", t0,
            f"no message on {name} satisfied the condition within {timeout:g} s "
            f"({len(seen)} message(s) received)",
        )  # fmt: skip

    def map_response(self, spec: ActionSpec, resp: Any, duration: float, name: str) -> CallResult:
        if spec.response_field is None:
            return CallResult("ok", spec.constant, duration, "", None)
        if not hasattr(resp, spec.response_field):
            return CallResult(
                "error", None, duration, f"response of {name} has no field '{spec.response_field}'"
            )
        raw = getattr(resp, spec.response_field)
        obs = spec.observation(raw)
        key = raw_key(raw)
        if obs is None:
            known = ", ".join(k for k, _ in spec.values or ())
            return CallResult(
                "error",
                None,
                duration,
                f"response {spec.response_field}={key[:80]!r} of {name} is not in the "
                f"mapping's values ({known})",
                key[:200],
            )
        return CallResult("ok", obs, duration, "", key[:200])

    def _fault(self, spec: ActionSpec, status: str, t0: float, detail: str) -> CallResult:
        """A failed call: the mapping's substitute observation if it names one, else the status."""
        sub = {
            "error": spec.on_error,
            "timeout": spec.on_timeout,
            "unavailable": spec.on_unavailable,
        }.get(status)
        log.warning("%s: %s", spec.name, detail)
        if sub is not None:
            return CallResult("ok", sub, time.monotonic() - t0, f"{status}: {detail}")
        return CallResult(status, None, time.monotonic() - t0, detail)


def _timed_out(r: CallResult) -> bool:
    """The call hit its deadline (also when the mapping substitutes an ``on_timeout`` symbol)."""
    return r.status == "timeout" or (r.status == "ok" and r.detail.startswith("timeout: "))


class ProgressWatch:
    """Watches a skill's progress-measure topic while it runs: a stall is more than
    ``STALL_PERIODS`` periods with no message, or none whose field changed; each stall is
    logged at once and becomes one ``stalled`` event (with ``resumed_after`` if it moved on)."""

    def __init__(self, rospy: Any, spec: ActionSpec, topic: str, cls: Any):
        assert spec.progress is not None
        self.spec = spec
        self.topic = topic
        self.field = spec.progress.field
        self.allowed = STALL_PERIODS * spec.progress.period
        self.t0 = time.monotonic()
        self.last_change = self.t0
        self.value: str | None = None
        self.messages = 0
        self.events: list[dict[str, Any]] = []
        self._current: dict[str, Any] | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._sub = rospy.Subscriber(topic, cls, self._on_message)
        self._thread = threading.Thread(target=self._watch, name=f"watch{topic}", daemon=True)
        self._thread.start()

    def _on_message(self, msg: Any) -> None:
        v = raw_key(getattr(msg, self.field) if self.field else msg)
        with self._lock:
            self.messages += 1
            if v == self.value:
                return
            now = time.monotonic()
            self.value, self.last_change = v, now
            if self._current is not None:
                self._current["resumed_after"] = round(now - self.t0, 3)
                log.info("%s: progress on %s resumed", self.spec.name, self.topic)
                self._current = None

    def _watch(self) -> None:
        step = min(0.05, self.allowed / 4)
        while not self._stop.wait(step):
            with self._lock:
                now = time.monotonic()
                quiet = now - self.last_change
                if self._current is not None or quiet <= self.allowed or len(self.events) >= 8:
                    continue
                what = "no message" if self.messages == 0 else f"no change (at {self.value})"
                detail = (
                    f"progress monitor: {self.spec.name} stalled: {what} on {self.topic} for "
                    f"{quiet:.2f} s (its progress measure's period is "
                    f"{self.spec.progress.period:g} s)"  # type: ignore[union-attr]
                )
                log.warning("%s", detail)
                self._current = {"event": "stalled", "action": self.spec.name,
                                 "topic": self.topic, "at": round(now - self.t0, 3),
                                 "detail": detail}  # fmt: skip
                self.events.append(self._current)

    def stop(self) -> tuple[dict[str, Any], ...]:
        self._stop.set()
        self._thread.join(1.0)
        self._sub.unregister()
        with self._lock:
            return tuple(dict(e) for e in self.events)
