"""The dispatcher's optional legacy listener: serves the original ROS-POMDP protocol, so the
original Java Solver (or any client of it) can drive a mapping unchanged (standard library only).

One connection per action: read ``name,a1,a2\\0`` (at most 1024 bytes within
``READ_TIMEOUT`` seconds in all, as the original did with one recv), check it against the
mapping exactly like a v1 request, call the service, answer ``name:<word>`` and close. The word
is the one the original Solver parses for the observation symbol the mapping made of the
robot's answer (``VOCABULARY``), whatever raw value the service returned. A refused or failed
request answers ``name:-1``, which the original Solver treats as "no observation". The old
protocol has no token, so this listener is loopback-only and the dispatcher refuses to serve it
when a token is set.
"""

from __future__ import annotations

import logging
import socket
import threading
import time

from rospomdp.protocol import legacy
from rospomdp.protocol.wire import ProtocolError
from rospomdp.ros.caller import CallResult
from rospomdp.ros.mapping import Mapping
from rospomdp.ros.server import Caller, ListenRefused, is_loopback

log = logging.getLogger(__name__)

#: the whole request must arrive within this many seconds (not per read)
READ_TIMEOUT = 10.0
#: at most this many original-protocol connections at a time; more are closed at once
MAX_LEGACY = 8
NO_OBSERVATION = "-1"
#: observation symbol -> the word the original ROS-POMDP Solver parses into ``obsrv_<name>``
#: (its observation parser: ``true`` 1, ``false`` 0, ``success_false`` 1, ``success_true`` 2). Any other
#: symbol (an RDDL observation value) is sent as it is.
VOCABULARY = {
    "success": "true",
    "failure": "false",
    "observed_true": "success_true",
    "observed_false": "success_false",
    "invalid": "invalid",
}


def original_word(symbol: str) -> str:
    """What the original Solver must read for ``symbol`` (see ``VOCABULARY``)."""
    return VOCABULARY.get(symbol, symbol)


class LegacyServer:
    """Accepts original-protocol connections on ``host:port`` until ``stop()``."""

    def __init__(self, mapping: Mapping, caller: Caller, host: str = "127.0.0.1", port: int = 1770):
        if not is_loopback(host):
            raise ListenRefused(f"the legacy protocol has no token: refusing to listen on {host}")
        self.mapping = mapping
        self.caller = caller
        self._stop = threading.Event()
        self._slots = threading.BoundedSemaphore(MAX_LEGACY)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, port))
        self._sock.listen(8)
        self._sock.settimeout(0.2)
        self.address: tuple[str, int] = self._sock.getsockname()[:2]

    def serve_forever(self) -> None:
        while not self._stop.is_set():
            try:
                conn, peer = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                break
            if not self._slots.acquire(blocking=False):
                log.warning("legacy %s: %d connections open already; closing", peer, MAX_LEGACY)
                conn.close()
                continue
            threading.Thread(target=self._serve_slot, args=(conn, peer), daemon=True).start()

    def _serve_slot(self, conn: socket.socket, peer: object) -> None:
        try:
            self._serve(conn, peer)
        except Exception:
            log.exception("legacy %s: internal error", peer)
        finally:
            self._slots.release()

    def start(self) -> threading.Thread:
        t = threading.Thread(target=self.serve_forever, name="legacy-listener", daemon=True)
        t.start()
        return t

    def stop(self) -> None:
        self._stop.set()
        try:
            self._sock.close()
        except OSError:
            pass

    def _serve(self, conn: socket.socket, peer: object) -> None:
        with conn:
            conn.settimeout(READ_TIMEOUT)
            name = "?"
            try:
                data = _read_request(conn)
                name, args = legacy.parse_request(data)
                value = self._run(name, args)
            except (ProtocolError, OSError) as e:
                log.warning("legacy %s: %s", peer, e)
                value = NO_OBSERVATION
            try:
                conn.sendall(f"{name}:{value}".encode("ascii", errors="replace"))
            except OSError as e:
                log.warning("legacy %s: cannot answer: %s", peer, e)

    def _run(self, name: str, args: list[str]) -> str:
        try:
            spec, binding = self.mapping.check_call(name, args)
        except ValueError as e:
            log.warning("legacy request refused: %s", e)
            return NO_OBSERVATION
        t0 = time.monotonic()
        try:
            r: CallResult = self.caller(spec, binding, spec.timeout)
        except Exception as e:
            log.exception("legacy %s failed", name)
            r = CallResult("error", None, time.monotonic() - t0, str(e))
        log.info("legacy %s%s -> %s %s %s", name, tuple(args), r.status, r.raw, r.detail)
        if r.status != "ok" or not r.observation:
            return NO_OBSERVATION
        return original_word(r.observation)


def _read_request(conn: socket.socket) -> bytes:
    """Up to the NUL (or EOF), at most ``legacy.MAX_REQUEST`` bytes, all within READ_TIMEOUT."""
    buf = bytearray()
    deadline = time.monotonic() + READ_TIMEOUT
    while b"\0" not in buf:
        left = deadline - time.monotonic()
        if left <= 0:
            raise ProtocolError("timeout", f"no complete request within {READ_TIMEOUT:g} s")
        conn.settimeout(left)
        chunk = conn.recv(legacy.MAX_REQUEST + 1 - len(buf))
        if not chunk:
            break
        buf += chunk
        if len(buf) > legacy.MAX_REQUEST:
            raise ProtocolError("too_large", f"legacy request exceeds {legacy.MAX_REQUEST} bytes")
    if not buf:
        raise ProtocolError("malformed", "empty legacy request")
    return bytes(buf)
