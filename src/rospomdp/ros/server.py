"""The dispatcher's TCP side: handshake, execute/cancel/ping, idempotent request ids, a journal.

Each request id runs at most once per journal: a repeated ``execute`` with a known id gets the
recorded result back (``replayed: true``) or waits for the run in progress, so a planner that
lost its connection can resend safely. With a journal file, a restarted dispatcher also knows
which requests were cut off mid-action and applies the action's ``on_interrupt`` policy.
Standard library only (the caller behind it is rospy).
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rospomdp.protocol import wire
from rospomdp.protocol.wire import (
    ConnectionClosed,
    FrameReader,
    FrameTooLarge,
    ProtocolError,
    error_msg,
    result_msg,
)
from rospomdp.ros.caller import CallResult
from rospomdp.ros.mapping import ActionSpec, Mapping

log = logging.getLogger(__name__)

#: a connection must complete its handshake (hello, token) within this many seconds
HELLO_TIMEOUT = 2.0
#: a connection with no frame (the planner pings while it waits) for this long is closed
IDLE_TIMEOUT = 120.0
#: connections still in their handshake; when full, the oldest is dropped for the newest
MAX_PENDING = 32
#: connections past the handshake; when full, an idle one is dropped (see ``_make_room``)
MAX_SESSIONS = 16
#: sessions from one client address; a client over it loses its own least active one first
MAX_PER_CLIENT = 8
#: default per-connection rate limit: ``execute`` frames per second, and the burst allowed
RATE = 10.0
BURST = 20
#: how many finished request ids are remembered for replay
MAX_REMEMBERED = 10000
#: fault injection for tests: the dispatcher process exits at once (as if SIGKILLed) at this
#: point of an action's life: ``before_call`` (journaled, robot not yet called),
#: ``after_answer`` (the robot answered, nothing journaled yet), ``before_reply`` (outcome
#: journaled, not yet sent)
CRASH_POINTS = ("before_call", "after_answer", "before_reply")

Caller = Callable[[ActionSpec, dict[str, str], float], CallResult]


class ListenRefused(Exception):
    """The dispatcher refuses to listen where asked (a non-loopback address without a token)."""


def is_loopback(host: str) -> bool:
    """True if every address ``host`` resolves to is a loopback address."""
    try:
        infos = socket.getaddrinfo(host, None)
    except socket.gaierror:
        return False
    addrs = {str(i[4][0]) for i in infos}
    return bool(addrs) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addrs)


@dataclass
class _Entry:
    rid: str
    action: str
    args: list[str]
    done: threading.Event = field(default_factory=threading.Event)
    response: dict[str, Any] | None = None
    interrupted: bool = False  # started by an earlier dispatcher process, never finished
    called: bool = False  # the robot's service was (about to be) called
    owner: int = 0  # the connection that sent (or re-attached to) it: only it may cancel


class Journal:
    """Request id -> what happened; optionally an append-only JSON-lines file that survives a
    restart (each line is flushed and fsync'ed before the action starts / its result is sent)."""

    def __init__(self, path: str | Path | None = None):
        self.path = Path(path) if path else None
        self.entries: dict[str, _Entry] = {}
        self._lock = threading.Lock()
        self._file = None
        if self.path is not None:
            self._load()
            self._file = open(self.path, "a", encoding="utf-8")

    def _load(self) -> None:
        assert self.path is not None
        if not self.path.exists():
            return
        with open(self.path, encoding="utf-8") as f:
            for n, line in enumerate(f, 1):
                try:
                    rec = json.loads(line)
                    rid = rec["id"]
                except (ValueError, KeyError, TypeError):
                    log.warning("%s:%d: skipping an unreadable journal line", self.path, n)
                    continue
                if rec.get("event") == "start":
                    e = _Entry(rid, rec.get("action", ""), list(rec.get("args", [])))
                    e.interrupted = True
                    prev = self.entries.get(rid)
                    e.called = prev is not None and prev.called  # once called, always called
                    self.entries[rid] = e
                elif rec.get("event") == "call" and rid in self.entries:
                    self.entries[rid].called = True
                elif rec.get("event") == "done" and rid in self.entries:
                    e = self.entries[rid]
                    e.response = rec.get("response")
                    e.interrupted = False
                    e.done.set()

    def _write(self, rec: dict[str, Any]) -> None:
        if self._file is None:
            return
        self._file.write(json.dumps(rec, separators=(",", ":")) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def get(self, rid: str) -> _Entry | None:
        with self._lock:
            return self.entries.get(rid)

    def start(self, rid: str, action: str, args: list[str]) -> tuple[_Entry, bool]:
        """The entry for ``rid`` and whether the caller must run it (False: known already)."""
        with self._lock:
            e = self.entries.get(rid)
            if e is not None and not e.interrupted:
                return e, False
            called = e is not None and e.called
            e = _Entry(rid, action, list(args))
            e.called = called
            self.entries[rid] = e
            self._write(
                {"event": "start", "id": rid, "action": action, "args": args, "t": time.time()}
            )
            if len(self.entries) > MAX_REMEMBERED:
                for old in list(self.entries)[: len(self.entries) - MAX_REMEMBERED]:
                    if self.entries[old].done.is_set():
                        del self.entries[old]
            return e, True

    def calling(self, e: _Entry) -> None:
        """Recorded (on disk) right before the robot's service is called: an entry started but
        never ``call``-ed did not reach the robot and may run after a restart."""
        with self._lock:
            e.called = True
            self._write({"event": "call", "id": e.rid, "t": time.time()})

    def finish(self, e: _Entry, response: dict[str, Any]) -> bool:
        """Record the response unless one is recorded already (e.g. cancelled); True if stored."""
        with self._lock:
            if e.done.is_set():
                self._write({"event": "late", "id": e.rid, "response": response, "t": time.time()})
                return False
            e.response = response
            e.interrupted = False
            self._write({"event": "done", "id": e.rid, "response": response, "t": time.time()})
            e.done.set()
            return True

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


@dataclass
class _Conn:
    """One accepted connection: whether it finished its handshake and what it did since."""

    sock: socket.socket
    serial: int
    opened: float
    last: float
    session: bool = False  # past the handshake
    executed: bool = False  # sent an accepted execute: a working planner
    running: int = 0  # its requests still in progress
    dropped: bool = False  # told to go (its thread frees the slot)
    client: str = ""  # the peer's address
    tokens: float = float(BURST)  # rate-limit bucket
    refill: float = 0.0


class DispatcherServer:
    """Serves the wire protocol on ``host:port`` and runs mapped actions through ``caller``.

    Robustness against other local processes: a connection that has not finished its handshake
    within ``hello_timeout`` is dropped, and such connections never hold a session slot (when
    ``MAX_PENDING`` of them wait, the oldest is dropped for the newest); when all ``MAX_SESSIONS``
    session slots are taken, a new session takes the slot of the least recently active one
    that never sent an accepted ``execute`` (else of an idle one with nothing running), so a
    working planner is never locked out by idle sockets. ``rate``/``burst`` bound each
    connection's ``execute`` frames per second.
    """

    def __init__(
        self,
        mapping: Mapping,
        caller: Caller,
        host: str = "127.0.0.1",
        port: int = wire.DEFAULT_PORT,
        token: str | None = None,
        journal: str | Path | None = None,
        max_frame: int = wire.MAX_FRAME,
        idle_timeout: float = IDLE_TIMEOUT,
        health: Callable[[], str | None] | None = None,
        hello_timeout: float = HELLO_TIMEOUT,
        rate: float = RATE,
        burst: int = BURST,
        crash_at: str | None = None,
        keeper: Any = None,
    ):
        if not is_loopback(host) and not token:
            raise ListenRefused(
                f"refusing to listen on {host}: a non-loopback address needs a shared token "
                "(--token or ROSPOMDP_TOKEN) that the planner presents in its handshake"
            )
        if crash_at is not None and crash_at not in CRASH_POINTS:
            raise ValueError(f"crash point {crash_at!r} is not one of {CRASH_POINTS}")
        self.mapping = mapping
        self.caller = caller
        self.token = token
        self.max_frame = max_frame
        self.idle_timeout = idle_timeout
        self.hello_timeout = hello_timeout
        self.rate = rate
        self.burst = burst
        self.crash_at = crash_at
        #: a ``keeper.KeeperClient``: calls go through it and interrupted requests are
        #: reconciled from its outcomes file (None: ``caller`` runs in this process)
        self.keeper = keeper
        self.journal = Journal(journal)
        self.health = health
        #: why serve_forever returned on its own (None: stopped by stop())
        self.failure: str | None = None
        self._stop = threading.Event()
        self._conns: dict[int, _Conn] = {}
        self._serial = 0
        self._conn_lock = threading.Lock()
        fam = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(fam, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, port))
        self._sock.listen(128)
        self._sock.settimeout(0.2)
        self.address: tuple[str, int] = self._sock.getsockname()[:2]

    # ---- lifecycle -------------------------------------------------------------------------
    def serve_forever(self) -> None:
        """Accept connections until ``stop()``; each connection gets its own thread."""
        log.info("listening on %s:%d (%d actions)", *self.address, len(self.mapping.actions))
        while not self._stop.is_set():
            if self.health is not None and (why := self.health()) is not None:
                self.failure = why
                log.error("stopping: %s", why)
                break
            try:
                conn, peer = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    break
                raise
            now = time.monotonic()
            with self._conn_lock:
                self._serial += 1
                c = _Conn(conn, self._serial, now, now, tokens=float(self.burst), refill=now,
                          client=str(peer[0]))  # fmt: skip
                pending = [x for x in self._conns.values() if not x.session and not x.dropped]
                if len(pending) >= MAX_PENDING:
                    oldest = min(pending, key=lambda x: x.opened)
                    log.warning("%d connections in their handshake: dropping the oldest",
                                len(pending))  # fmt: skip
                    oldest.dropped = True
                    _drop(oldest.sock)
                self._conns[c.serial] = c
            threading.Thread(target=self._serve_conn, args=(c, peer), daemon=True).start()

    def stop(self) -> None:
        self._stop.set()
        try:
            self._sock.close()
        except OSError:
            pass
        with self._conn_lock:
            for c in list(self._conns.values()):
                _drop(c.sock)
        self.journal.close()

    def _make_room(self, me: _Conn) -> bool:
        """Promote ``me`` to a session. If its client address has ``MAX_PER_CLIENT`` sessions,
        or all ``MAX_SESSIONS`` are taken, another session of that client (else of anyone)
        goes: the least recently active one that never sent an accepted execute, else one with
        nothing running; if there is none, ``me`` is refused."""
        with self._conn_lock:
            sessions = [x for x in self._conns.values() if x.session and not x.dropped]
            mine = [x for x in sessions if x.client == me.client]
            pool = mine if len(mine) >= MAX_PER_CLIENT else sessions
            if len(mine) >= MAX_PER_CLIENT or len(sessions) >= MAX_SESSIONS:
                idle = [x for x in pool if not x.executed] or [x for x in pool if x.running == 0]
                if not idle:
                    return False
                victim = min(idle, key=lambda x: x.last)
                log.warning("session slots taken (%d of %d, %d of %d for %s): dropping the "
                            "least active one", len(sessions), MAX_SESSIONS, len(mine),
                            MAX_PER_CLIENT, me.client)  # fmt: skip
                victim.dropped = True
                _drop(victim.sock)
            me.session = True
            return True

    # ---- one connection --------------------------------------------------------------------
    def _serve_conn(self, c: _Conn, peer: Any) -> None:
        conn = c.sock
        conn.settimeout(wire.SEND_TIMEOUT)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        reader = FrameReader(conn, self.max_frame)
        wlock = threading.Lock()
        alive = threading.Event()
        alive.set()

        def send(msg: dict[str, Any]) -> None:
            if not alive.is_set():
                return
            with wlock:
                try:
                    wire.send(conn, msg, self.max_frame)
                except ConnectionClosed:
                    alive.clear()
                except FrameTooLarge as e:  # cannot happen for our own results; be safe anyway
                    log.error("dropping an oversized reply: %s", e)

        try:
            extra_objects = self._handshake(reader, send, peer)
            if extra_objects is None:
                return
            if not self._make_room(c):
                send(error_msg("busy", f"all {MAX_SESSIONS} sessions have requests running"))
                return
            while alive.is_set() and not self._stop.is_set():
                msg = reader.read(self.idle_timeout)
                if msg is None:
                    log.info("%s: idle for %g s, closing", peer, self.idle_timeout)
                    send(error_msg("idle", f"no frame for {self.idle_timeout:g} s"))
                    return
                c.last = time.monotonic()
                self._handle(msg, send, extra_objects, c)
        except ProtocolError as e:
            log.warning("%s: %s; closing the connection", peer, e)
            send(error_msg(e.code, e.detail))
        except ConnectionClosed as e:
            log.info("%s: %s", peer, e)
        except Exception as e:
            log.exception("%s: internal error; closing the connection", peer)
            send(error_msg("internal", f"dispatcher error: {type(e).__name__}: {e}"))
        finally:
            alive.clear()
            with self._conn_lock:
                self._conns.pop(c.serial, None)
            try:
                conn.close()
            except OSError:
                pass

    def _handshake(
        self, reader: FrameReader, send: Callable[[dict[str, Any]], None], peer: Any
    ) -> dict[str, list[str]] | None:
        msg = reader.read(self.hello_timeout)
        if msg is None or msg["type"] != "hello":
            log.info("%s: no hello within %g s; closing", peer, self.hello_timeout)
            send(
                error_msg(
                    "handshake", f"the first frame must be 'hello', within {self.hello_timeout:g} s"
                )
            )
            return None
        if self.token is not None:
            got = msg.get("token")
            if not isinstance(got, str) or not hmac.compare_digest(
                got.encode(), self.token.encode()
            ):
                log.warning("%s: handshake with a wrong or missing token", peer)
                send(error_msg("auth", "wrong or missing token"))
                return None
        m = self.mapping
        if m.model is not None and msg["model"] != m.model:
            send(
                error_msg(
                    "model", f"this dispatcher serves model '{m.model}', not '{msg['model']}'"
                )
            )
            return None
        if m.model_hash is not None and msg["model_hash"] != m.model_hash:
            send(
                error_msg(
                    "model",
                    f"model hash {msg['model_hash']} differs from the mapping's "
                    f"{m.model_hash}; regenerate the mapping or load the same model",
                )
            )
            return None
        extra = {t: list(v) for t, v in (msg.get("objects") or {}).items()}
        send(
            {
                "type": "welcome",
                "server": "rospomdp-dispatcher",
                "session": uuid.uuid4().hex,
                "max_frame": self.max_frame,
                "actions": {a.name: [list(p) for p in a.params] for a in m.actions.values()},
                "limits": {a.name: [a.timeout, a.wait] for a in m.actions.values()},
            }
        )
        log.info("%s: planner for model %s (%s) connected", peer, msg["model"], msg["model_hash"])
        return extra

    def _handle(
        self,
        msg: dict[str, Any],
        send: Callable[[dict[str, Any]], None],
        extra: dict[str, list[str]],
        c: _Conn,
    ) -> None:
        kind = msg["type"]
        if kind == "ping":
            send({"type": "pong", "t": msg.get("t")})
        elif kind == "execute":
            wait = self._rate_limited(c)
            if wait > 0:
                send(
                    result_msg(
                        msg["id"],
                        "error",
                        detail=f"refused: more than {self.rate:g} requests per second "
                        f"(burst {self.burst}) on this connection",
                        refused=True,
                        retry_after=round(wait, 3),
                    )
                )
                return
            self._execute(msg, send, extra, c)
        elif kind == "cancel":
            self._cancel(msg["id"], send, c)
        else:
            raise ProtocolError("unexpected", f"a planner does not send '{kind}'")

    def _rate_limited(self, c: _Conn) -> float:
        """Token bucket: ``rate`` executes per second, bursts up to ``burst``; 0 if this one may
        go, else the seconds until one may (sent as ``retry_after``; nothing was journaled, so
        the same id may be sent again then)."""
        now = time.monotonic()
        c.tokens = min(float(self.burst), c.tokens + (now - c.refill) * self.rate)
        c.refill = now
        if c.tokens < 1.0:
            return (1.0 - c.tokens) / self.rate
        c.tokens -= 1.0
        return 0.0

    def _execute(
        self,
        msg: dict[str, Any],
        send: Callable[[dict[str, Any]], None],
        extra: dict[str, list[str]],
        c: _Conn,
    ) -> None:
        rid, action, args = msg["id"], msg["action"], msg["args"]
        try:
            spec, binding = self.mapping.check_call(action, args, extra)
        except ValueError as e:
            log.warning("refused %s %s%s: %s", rid, action, tuple(args), e)
            send(result_msg(rid, "error", detail=f"refused: {e}", refused=True))
            return
        known = self.journal.get(rid)
        if known is not None and (known.action != action or known.args != list(args)):
            send(
                result_msg(
                    rid,
                    "error",
                    detail=(
                        f"refused: request id {rid} was already used for {known.action}{tuple(known.args)}"
                    ),
                    refused=True,
                )
            )
            return
        if known is not None and known.interrupted and known.called:
            # cut off mid-call by an earlier dispatcher: the robot may have acted. Reconcile
            # from the keeper's outcomes (the real answer, or wait for the keeper still on it)
            entry, _ = self.journal.start(rid, action, args)
            entry.owner = c.serial
            c.executed = True
            threading.Thread(
                target=self._reconcile, args=(entry, spec, binding, msg, c), daemon=True
            ).start()
            self._reply_when_done(entry, send, replayed=True)
            return
        entry, run = self.journal.start(rid, action, args)
        entry.owner = c.serial
        c.executed = True
        if run:
            timeout = float(msg.get("timeout") or spec.timeout)
            c.running += 1
            threading.Thread(
                target=self._run, args=(entry, spec, binding, timeout, c), daemon=True
            ).start()
        else:
            log.info(
                "request %s is known: %s", rid, "replaying" if entry.done.is_set() else "waiting"
            )

        self._reply_when_done(entry, send, replayed=not run)

    def _reply_when_done(
        self, entry: _Entry, send: Callable[[dict[str, Any]], None], replayed: bool
    ) -> None:
        def reply() -> None:
            entry.done.wait()
            assert entry.response is not None
            out = dict(entry.response)
            if replayed:
                out["replayed"] = True
            if self.crash_at == "before_reply":
                _crash("before_reply", entry.rid)
            send(out)

        threading.Thread(target=reply, daemon=True).start()

    def _reconcile(
        self,
        entry: _Entry,
        spec: ActionSpec,
        binding: dict[str, str],
        msg: dict[str, Any],
        c: _Conn,
    ) -> None:
        """An interrupted, called request: its outcome from the keeper's record (waiting while
        the keeper that has it still runs); only if no keeper has it, ``on_interrupt``."""
        state, result = "lost", None
        if self.keeper is not None:
            me = self.keeper.proc.pid
            state, result = self.keeper.outcomes.state(entry.rid, me)
            while state == "running":
                time.sleep(0.1)
                state, result = self.keeper.outcomes.state(entry.rid, me)
        if state == "never":
            log.info("%s: journaled but never handed to the robot: running it now", entry.rid)
            c.running += 1
            self._run(entry, spec, binding, float(msg.get("timeout") or spec.timeout), c)
            return
        if state == "done" and result is not None:
            log.info("%s: outcome recovered from the call keeper's record", entry.rid)
            extra = {"raw": result["raw"]} if result.get("raw") is not None else {}
            if result.get("events"):
                extra["monitor"] = list(result["events"])
            self.journal.finish(
                entry,
                result_msg(
                    entry.rid,
                    str(result["status"]),
                    result.get("observation"),
                    float(result.get("duration", 0.0)),
                    str(result.get("detail", "")),
                    recovered=True,
                    **extra,
                ),
            )
            return
        if spec.on_interrupt == "retry":
            log.warning("%s: outcome lost; running it again (on_interrupt: retry)", entry.rid)
            c.running += 1
            self._run(entry, spec, binding, float(msg.get("timeout") or spec.timeout), c)
            return
        self.journal.finish(
            entry,
            result_msg(
                entry.rid,
                "error",
                detail=(
                    f"interrupted: the dispatcher and its call keeper stopped while "
                    f"{entry.action}{tuple(entry.args)} ran; whether the robot did it is "
                    "unknown (on_interrupt: report). Check the robot before going on"
                ),
                interrupted=True,
            ),
        )

    def _run(
        self,
        entry: _Entry,
        spec: ActionSpec,
        binding: dict[str, str],
        timeout: float,
        c: _Conn,
    ) -> None:
        log.info(
            "executing %s %s%s (timeout %g s)", entry.rid, spec.name, tuple(entry.args), timeout
        )
        try:
            self.journal.calling(entry)
            if self.crash_at == "before_call":
                _crash("before_call", entry.rid)
            try:
                if self.keeper is not None:
                    r = self.keeper.call(entry.rid, spec, binding, timeout)
                else:
                    r = self.caller(spec, binding, timeout)
            except Exception as e:
                log.exception("caller failed on %s", entry.rid)
                r = CallResult("error", None, 0.0, f"dispatcher error: {type(e).__name__}: {e}")
            if self.crash_at == "after_answer":
                _crash("after_answer", entry.rid)
            log.info("%s -> %s %s %s", entry.rid, r.status, r.observation, r.detail)
            extra: dict[str, Any] = {"raw": r.raw} if r.raw is not None else {}
            if r.feedback:
                extra["feedback"] = r.feedback
                if r.progress is not None:
                    extra["progress"] = r.progress
            if r.events:  # monitoring: runtime overrun, stalled progress
                extra["monitor"] = list(r.events)
            self.journal.finish(
                entry,
                result_msg(entry.rid, r.status, r.observation, r.duration, r.detail, **extra),
            )
        finally:
            c.running -= 1

    def _cancel(self, rid: str, send: Callable[[dict[str, Any]], None], c: _Conn) -> None:
        e = self.journal.get(rid)
        if e is None:
            send(result_msg(rid, "error", detail=f"cancel: no request {rid}"))
            return
        if e.owner != c.serial:
            log.warning("cancel of %s from a connection that did not send it: refused", rid)
            send(
                result_msg(
                    rid,
                    "error",
                    detail=f"refused: cancel of {rid}, which another connection sent",
                    refused=True,
                )
            )
            return
        stored = self.journal.finish(
            e,
            result_msg(
                rid,
                "cancelled",
                detail=(
                    "cancelled by the planner; an action goal is cancelled, a ROS service call "
                    "cannot be aborted; a late result is journaled but not reported"
                ),
            ),
        )
        if not stored:  # already finished: the execute's own reply carries the result
            log.info("cancel of %s after it finished", rid)
        elif self.keeper is not None:  # an action goal stops (is preempted); a service runs on
            self.keeper.cancel(rid)


def _drop(sock: socket.socket) -> None:
    """Wake the connection's thread (its read sees EOF) so it closes and frees its slot."""
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass


def _crash(point: str, rid: str) -> None:
    log.error("fault injection: exiting at %s of %s", point, rid)
    logging.shutdown()
    os._exit(86)
