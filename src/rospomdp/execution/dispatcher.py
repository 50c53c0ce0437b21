"""The planner side of the wire protocol: an ``Executor`` that runs actions on a ROS dispatcher.

``DispatcherExecutor("tcp://127.0.0.1:1771", ...)`` speaks protocol v1 (docs/protocol.md):
it handshakes, sends ``execute`` with a request id, pings while it waits, and maps the result to
an ``Outcome``. A dispatcher that cannot be reached is waited for, with exponential backoff and
a warning at each attempt, for as long as it takes (or ``max_outage`` seconds), and the *same*
request id is resent, which the dispatcher answers from its journal instead of running the
action twice. Malformed frames from a reachable dispatcher are retried ``retries`` times, then
end the step with status ``error``. ``legacy://HOST:PORT`` speaks the original ROS-POMDP
protocol, which cannot ask again: a request whose answer is lost ends the step with ``error``
and what the operator must check. Every observation is checked against the symbols the
planner allows for that action. ``on_send(call, request_id)``, if set, is called before a
request first goes out (the episode loop logs it as *sent*).
"""

from __future__ import annotations

import logging
import os
import socket
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from rospomdp.errors import RospomdpError
from rospomdp.execution.executor import ActionCall, Outcome
from rospomdp.model.pomdp import INVALID
from rospomdp.protocol import legacy, wire
from rospomdp.protocol.wire import ConnectionClosed, FrameReader, ProtocolError

log = logging.getLogger(__name__)

Observations = Mapping[str, Sequence[str]] | Callable[[ActionCall], Sequence[str] | None]

#: handshake refusals that no retry can fix
_FATAL = {"auth", "model", "version", "handshake"}


class DispatcherError(RospomdpError):
    """The dispatcher cannot be used at all (bad URL)."""


@dataclass(frozen=True)
class Endpoint:
    mode: str  # "v1" or "legacy"
    host: str
    port: int


def parse_url(url: str) -> Endpoint:
    """``tcp://HOST:PORT`` (protocol v1) or ``legacy://HOST:PORT`` (original ROS-POMDP)."""
    u = urlsplit(url)
    modes = {"tcp": "v1", "legacy": "legacy"}
    if u.scheme not in modes or not u.hostname:
        raise DispatcherError(
            f"executor URL {url!r}: expected tcp://HOST:PORT or legacy://HOST:PORT"
        )
    default = wire.DEFAULT_PORT if u.scheme == "tcp" else wire.LEGACY_PORT
    try:
        port = u.port or default
    except ValueError:
        raise DispatcherError(
            f"executor URL {url!r}: the port is not a number in 1..65535"
        ) from None
    return Endpoint(modes[u.scheme], u.hostname, port)


class DispatcherExecutor:
    """Executes ``ActionCall``s on a dispatcher over TCP; see the module docstring.

    ``observations`` gives the allowed symbols per action (a ``{schema: symbols}`` mapping or a
    callable on the call); ``invalid`` is always allowed. In legacy mode their order also
    decodes numeric answers (``i`` -> ``symbols[i]``). ``episode`` + ``start_seq`` make request
    ids deterministic (``<episode>-<seq>``), so a resumed planner re-asking step ``seq`` gets the
    dispatcher's recorded result rather than a second execution.
    """

    def __init__(
        self,
        url: str,
        *,
        model_name: str = "",
        model_hash: str = "",
        token: str | None = None,
        observations: Observations | None = None,
        objects: Mapping[str, Sequence[str]] | None = None,
        episode: str | None = None,
        start_seq: int = 0,
        connect_timeout: float = 5.0,
        retries: int = 5,
        backoff: float = 0.2,
        max_backoff: float = 5.0,
        max_outage: float | None = None,
        heartbeat: float = 2.0,
        default_timeout: float = 60.0,
        slack: float = 10.0,
        max_frame: int = wire.MAX_FRAME,
    ):
        self.endpoint = parse_url(url)
        self.url = url
        self.model_name = model_name
        self.model_hash = model_hash
        self.token = token if token is not None else os.environ.get("ROSPOMDP_TOKEN")
        self.observations = observations
        self.objects = {k: list(v) for k, v in (objects or {}).items()}
        self.episode = episode or uuid.uuid4().hex[:12]
        self.seq = start_seq
        self.connect_timeout = connect_timeout
        self.retries = retries
        self.backoff = backoff
        self.max_backoff = max_backoff
        self.max_outage = max_outage
        self.on_send: Callable[[ActionCall, str], None] | None = None
        self.heartbeat = heartbeat
        self.default_timeout = default_timeout
        self.slack = slack
        self.max_frame = max_frame
        self._sock: socket.socket | None = None
        self._reader: FrameReader | None = None
        self.welcome: dict[str, Any] | None = None
        self.reconnects = 0
        self._unsettled: tuple[ActionCall, str] | None = None
        self._step: int | None = None
        self._tries = 0

    @classmethod
    def for_model(cls, url: str, model: Any, **options: Any) -> DispatcherExecutor:
        """An executor for ``model``: its name and hash in the handshake, its observation
        symbols per action, its objects per type; ``options`` as for the constructor."""
        options.setdefault("model_name", model.name)
        options.setdefault("model_hash", model.content_hash)
        options.setdefault("observations", model_observations(model))
        options.setdefault("objects", model_objects(model))
        return cls(url, **options)

    # ---- Executor ------------------------------------------------------------------------
    def execute(
        self, call: ActionCall, timeout: float | None = None, request_id: str | None = None
    ) -> Outcome:
        """Run ``call`` on the robot; never raises for robot or network faults (see status)."""
        rid = request_id or self._next_id(call)
        if self.endpoint.mode == "legacy":
            t = timeout if timeout is not None else self.default_timeout
            out = self._execute_legacy(call, t, rid)
        else:
            out = self._execute_v1(call, timeout, rid)
        # the dispatcher could not be reached: whether it ran the request is unknown, so the
        # next execute of the same call reuses the id (the dispatcher replays if it did run)
        self._unsettled = (call, rid) if out.status == "unavailable" else None
        return out

    def set_step(self, t: int, tries: int = 0) -> None:
        """Tie request ids to the episode step (``<episode>-t<t>-<k>``, k = tries of that
        step, from ``tries``), so a planner resumed from its log asks for step ``t`` under the
        same id and gets the dispatcher's recorded result instead of a second execution."""
        self._step = t
        self._tries = tries

    @property
    def can_ask_again(self) -> bool:
        """Whether a request can be asked again without running it twice (not legacy)."""
        return self.endpoint.mode == "v1"

    def _next_id(self, call: ActionCall) -> str:
        if self._unsettled is not None and self._unsettled[0] == call:
            return self._unsettled[1]
        if self._step is not None:
            rid = f"{self.episode}-t{self._step}-{self._tries}"
            self._tries += 1
            return rid
        rid = f"{self.episode}-{self.seq}"
        self.seq += 1
        return rid

    def close(self) -> None:
        self._disconnect()

    def __enter__(self) -> DispatcherExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- protocol v1 ---------------------------------------------------------------------
    def _connect(self) -> None:
        ep = self.endpoint
        s = socket.create_connection((ep.host, ep.port), timeout=self.connect_timeout)
        s.settimeout(wire.SEND_TIMEOUT)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        reader = FrameReader(s, self.max_frame)
        try:
            hello: dict[str, Any] = {
                "type": "hello",
                "model": self.model_name,
                "model_hash": self.model_hash,
                "client": "rospomdp",
            }
            if self.token:
                hello["token"] = self.token
            if self.objects:
                hello["objects"] = self.objects
                if len(wire.encode(hello, 1 << 30)) > self.max_frame:
                    log.warning("model objects do not fit the handshake frame; not sending them")
                    del hello["objects"]
            wire.send(s, hello, self.max_frame)
            msg = reader.read(self.connect_timeout)
        except BaseException:
            s.close()
            raise
        if msg is None:
            s.close()
            raise ConnectionClosed(f"no handshake answer within {self.connect_timeout:g} s")
        if msg["type"] == "error":
            s.close()
            raise ProtocolError(msg["code"], msg["detail"])
        if msg["type"] != "welcome":
            s.close()
            raise ProtocolError("handshake", f"expected 'welcome', got '{msg['type']}'")
        self._sock, self._reader, self.welcome = s, reader, msg
        log.info("connected to dispatcher %s:%d", ep.host, ep.port)

    def _disconnect(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            except OSError:
                pass
        self._sock = self._reader = None

    def _limit(self, call: ActionCall, timeout: float | None) -> float:
        """How long the dispatcher may take: the given timeout, else the mapping's limit for
        the action (from the handshake), else ``default_timeout``; plus its service wait."""
        limits = (self.welcome or {}).get("limits", {}).get(call.schema)
        if limits is not None:  # [timeout, wait], checked by wire.decode
            t, wait = float(limits[0]), float(limits[1])
            return (timeout if timeout is not None else t) + wait
        return timeout if timeout is not None else self.default_timeout

    def _execute_v1(self, call: ActionCall, timeout: float | None, rid: str) -> Outcome:
        t0 = time.monotonic()
        request: dict[str, Any] = {
            "type": "execute",
            "id": rid,
            "action": call.schema,
            "args": list(call.args),
        }
        if timeout is not None:
            request["timeout"] = timeout
        faults = 0  # protocol faults of a reachable dispatcher
        attempts = 0
        down_since: float | None = None
        streak = 0
        announced = False
        last_error = ""
        while True:
            attempts += 1
            try:
                if self._sock is None:
                    self._connect()
                    if down_since is not None:
                        log.warning(
                            "dispatcher %s is back after %.1f s; resending request %s",
                            self.url, time.monotonic() - down_since, rid,
                        )  # fmt: skip
                        self.reconnects += 1
                        down_since = None
                assert self._sock is not None and self._reader is not None
                if not announced and self.on_send is not None:
                    self.on_send(call, rid)
                announced = True
                wire.send(self._sock, request, self.max_frame)
                # the dispatcher enforces the timeout itself; this deadline only guards
                # against one that stays connected and never answers
                deadline = time.monotonic() + self._limit(call, timeout) + self.slack
                msg = self._await_result(rid, deadline)
                if msg is None:
                    # connected, yet no result past the dispatcher's own deadline: the robot
                    # may be acting still, so this is not a timeout the loop would retry
                    # under a new id (which could run the action twice)
                    self._cancel(rid)
                    return self._outcome(
                        call, rid, "error", None, t0,
                        f"no result within {self._limit(call, timeout):g} s + "
                        f"{self.slack:g} s slack from a connected dispatcher; request {rid} "
                        "may have run (resume asks it again)",
                        attempts - 1, extra={"unknown_fate": True},
                    )  # fmt: skip
                if msg.get("refused") and "retry_after" in msg:  # rate-limited: not run
                    pause = min(float(msg["retry_after"]), self.max_backoff)
                    log.info("dispatcher rate limit: resending %s in %.2f s", rid, pause)
                    time.sleep(pause)
                    continue
                return self._from_result(call, rid, msg, t0, attempts - 1)
            except ProtocolError as e:
                self._disconnect()
                if e.code in _FATAL:
                    return self._outcome(
                        call, rid, "stopped", None, t0,
                        f"dispatcher refused the handshake: {e}", attempts - 1,
                    )  # fmt: skip
                faults += 1
                last_error = str(e)
                if faults > self.retries:
                    return self._outcome(
                        call, rid, "error", None, t0,
                        f"dispatcher {self.url} broke the protocol {faults} time(s), last: "
                        f"{last_error}; request {rid} may have run (resume asks it again)",
                        attempts - 1, extra={"protocol_fault": True},
                    )  # fmt: skip
                pause = min(self.max_backoff, self.backoff * 2 ** (faults - 1))
                log.warning(
                    "dispatcher %s: %s; retry %d/%d in %.2f s (request %s)",
                    self.url, last_error, faults, self.retries, pause, rid,
                )  # fmt: skip
                time.sleep(pause)
            except (ConnectionClosed, OSError) as e:
                self._disconnect()
                last_error = (
                    str(e) if isinstance(e, ConnectionClosed) else f"{type(e).__name__}: {e}"
                )
                now = time.monotonic()
                if down_since is None:
                    down_since = now
                    streak = 0
                streak += 1
                out_for = now - down_since
                if self.max_outage is not None and out_for >= self.max_outage:
                    return self._outcome(
                        call, rid, "unavailable", None, t0,
                        f"dispatcher {self.url} unreachable for {out_for:.1f} s after "
                        f"{attempts} attempt(s): {last_error}",
                        attempts - 1,
                    )  # fmt: skip
                pause = min(self.max_backoff, self.backoff * 2 ** (streak - 1))
                if self.max_outage is not None:
                    pause = min(pause, max(0.0, self.max_outage - out_for))
                log.warning(
                    "dispatcher %s unreachable for %.1f s (%s); waiting for it, next try in "
                    "%.2f s (request %s)",
                    self.url, out_for, last_error, pause, rid,
                )  # fmt: skip
                time.sleep(pause)

    def _await_result(self, rid: str, deadline: float) -> dict[str, Any] | None:
        """Read until the result for ``rid``; ping every ``heartbeat`` s; a silent peer for three
        heartbeats counts as a dropped connection."""
        assert self._sock is not None and self._reader is not None
        last_rx = time.monotonic()
        while True:
            now = time.monotonic()
            if now >= deadline:
                return None
            msg = self._reader.read(min(self.heartbeat, deadline - now))
            if msg is None:
                if time.monotonic() - last_rx > 3 * self.heartbeat:
                    # connected yet silent: a fault of the dispatcher, not an outage
                    raise ProtocolError(
                        "silent", f"no answer to heartbeats for {3 * self.heartbeat:g} s"
                    )
                wire.send(self._sock, {"type": "ping", "t": time.time()}, self.max_frame)
                continue
            last_rx = time.monotonic()
            kind = msg["type"]
            if kind == "result" and msg["id"] == rid:
                return msg
            if kind == "error":
                raise ProtocolError(
                    msg["code"], f"dispatcher closed the connection: {msg['detail']}"
                )
            if kind == "result":
                log.info("ignoring a stale result for %s", msg["id"])
            # pong and anything else: just proof of life

    def _cancel(self, rid: str) -> None:
        if self._sock is None:
            return
        try:
            wire.send(self._sock, {"type": "cancel", "id": rid}, self.max_frame)
        except (ConnectionClosed, ProtocolError):
            pass
        self._disconnect()  # drop any late frames with the connection

    def _from_result(
        self, call: ActionCall, rid: str, msg: dict[str, Any], t0: float, failures: int
    ) -> Outcome:
        status = msg["status"]
        obs = msg.get("observation")
        detail = msg.get("detail", "")
        extra: dict[str, Any] = {
            k: msg[k]
            for k in (
                "replayed",
                "raw",
                "refused",
                "interrupted",
                "recovered",
                "feedback",
                "progress",
                "monitor",
            )
            if k in msg
        }
        if status == "ok":
            return self._outcome(call, rid, "ok", obs, t0, detail, failures, msg["duration"], extra)
        return self._outcome(call, rid, status, None, t0, detail, failures, msg["duration"], extra)

    # ---- legacy --------------------------------------------------------------------------
    def _execute_legacy(self, call: ActionCall, timeout: float, rid: str) -> Outcome:
        """One connection per action. Only an unreachable server is retried (nothing was sent);
        once the request went out, the old protocol cannot tell a resend from a new action, so a
        lost or unusable answer ends the step with ``error`` and what the operator must check."""
        t0 = time.monotonic()
        ep = self.endpoint
        failures = 0
        if self.on_send is not None:
            self.on_send(call, rid)
        while True:
            try:
                value = legacy.call(ep.host, ep.port, call.schema, list(call.args), timeout)
                break
            except legacy.AnswerLost as e:
                return self._outcome(
                    call, rid, "error", None, t0,
                    f"legacy dispatcher {ep.host}:{ep.port}: {call.name} was sent but its answer "
                    f"was lost ({e}); the original protocol cannot ask again, so it is not "
                    "resent. Check on the robot whether it ran, then resume",
                    failures, extra={"unknown_fate": True},
                )  # fmt: skip
            except OSError as e:  # refused / unreachable: nothing was sent
                failures += 1
                if failures > self.retries:
                    return self._outcome(
                        call, rid, "unavailable", None, t0,
                        f"legacy dispatcher {ep.host}:{ep.port}: {e}", failures - 1,
                    )  # fmt: skip
                time.sleep(min(self.max_backoff, self.backoff * 2 ** (failures - 1)))
            except ProtocolError as e:  # the request cannot be encoded: nothing was sent
                return self._outcome(call, rid, "error", None, t0, f"legacy: {e}", failures)
        symbols = self._symbols(call)
        obs = legacy.decode_value(value, symbols)
        if obs is None:
            return self._outcome(
                call, rid, "error", None, t0,
                f"legacy answer {value!r} carries no observation", failures,
            )  # fmt: skip
        return self._outcome(call, rid, "ok", obs, t0, "", failures, extra={"raw": value})

    # ---- shared --------------------------------------------------------------------------
    def _symbols(self, call: ActionCall) -> Sequence[str] | None:
        if self.observations is None:
            return None
        if callable(self.observations):
            return self.observations(call)
        return self.observations.get(call.schema)

    def _outcome(
        self,
        call: ActionCall,
        rid: str,
        status: str,
        obs: str | None,
        t0: float,
        detail: str,
        failures: int,
        duration: float | None = None,
        extra: dict[str, Any] | None = None,
    ) -> Outcome:
        info = {"request_id": rid, "attempts": failures + 1, **(extra or {})}
        if status == "ok":
            symbols = self._symbols(call)
            if obs is None or (symbols is not None and obs != INVALID and obs not in symbols):
                allowed = ", ".join([*(symbols or ()), INVALID])
                detail = (
                    f"unknown observation {obs!r} for {call.name}; expected one of {allowed}"
                    + (f" ({detail})" if detail else "")
                )
                status, obs = "error", None
                info["unknown_observation"] = True
        d = duration if duration is not None else time.monotonic() - t0
        if status != "ok":
            log.warning("%s (%s): %s: %s", call.name, rid, status, detail)
        return Outcome(
            observation=obs,
            duration=float(d),
            status=status,  # type: ignore[arg-type]
            detail=detail,
            extra=info,
        )


def make_executor(url: str, **options: Any) -> DispatcherExecutor:
    """The executor for a ``--executor`` URL (tcp:// or legacy://); options as for the class."""
    return DispatcherExecutor(url, **options)


def model_observations(model: Any) -> dict[str, tuple[str, ...]]:
    """``{schema: symbols}`` for ``observations=``: each action's observation symbols in
    observation-value order (its observation fluent's enum; bool -> false, true)."""
    from rospomdp.ros.scaffold import action_symbols

    return {a.name: action_symbols(model, a) for a in model.actions.values()}


def model_objects(model: Any) -> dict[str, list[str]]:
    """``{type: objects}`` for ``objects=``: lets the dispatcher check argument types that its
    mapping does not list."""
    return {t.name: list(t.objects) for t in model.types.values() if not t.enum}
