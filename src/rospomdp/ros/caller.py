"""Calls the ROS service of one mapped action, with a hard deadline, and maps the response.

rospy's ``ServiceProxy.__call__`` has no timeout, so each call runs in its own daemon thread and
the caller waits on a future with ``result(timeout=...)``; a hung handler leaves that thread
blocked but never the dispatcher.
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from typing import Any

from rospomdp.ros.mapping import ActionSpec, Mapping, raw_key
from rospomdp.ros.srvgen import ServiceTypeError, generate_srv_modules, service_class

log = logging.getLogger(__name__)

#: At most this many calls may be stuck in hung handlers before new calls are refused.
MAX_STUCK = 16


@dataclass(frozen=True)
class CallResult:
    """What one service call gave: protocol status, observation symbol, detail and raw value."""

    status: str
    observation: str | None
    duration: float
    detail: str = ""
    raw: str | None = None


class RosCaller:
    """Executes mapped actions as rospy service calls (the node must be initialised already)."""

    def __init__(self, mapping: Mapping, srv_root: str | None = None):
        import rospy

        self._rospy = rospy
        self.mapping = mapping
        if mapping.srv_files:
            generate_srv_modules(mapping.srv_files, srv_root)
        self._classes: dict[str, Any] = {}
        for spec in mapping.actions.values():  # fail at start-up, not at the first call
            self._classes[spec.srv_type] = service_class(spec.srv_type)
            self._check_fields(spec)
        self._stuck = 0
        self._lock = threading.Lock()

    def _check_fields(self, spec: ActionSpec) -> None:
        cls = self._classes[spec.srv_type]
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

    def call(self, spec: ActionSpec, binding: dict[str, str], timeout: float) -> CallResult:
        """Wait for the service (``spec.wait``), call it, map the response; never blocks past
        ``timeout`` (plus the wait)."""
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
            except BaseException as e:  # noqa: BLE001 - everything goes back to the caller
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
        except Exception as e:  # noqa: BLE001 - e.g. a genpy serialisation error
            return self._fault(
                spec, "error", t0, f"service {name} call raised {type(e).__name__}: {e}"
            )
        return self.map_response(spec, resp, time.monotonic() - t0, name)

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
