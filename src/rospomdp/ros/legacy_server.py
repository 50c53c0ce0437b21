"""The dispatcher's optional legacy listener: serves the original ROS-POMDP protocol, so the
original Java Solver (or any client of it) can drive a mapping unchanged (standard library only).

One connection per action: read ``name,a1,a2\\0`` (at most 1024 bytes, as the original did),
check it against the mapping exactly like a v1 request, call the service, answer
``name:<raw response value>`` and close. The raw value is what the robot's service returned
(the original dispatcher's ``response.result``). A refused or failed request answers
``name:-1``, which the original Solver treats as "no observation". The old protocol has no
token, so this listener is loopback-only.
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

READ_TIMEOUT = 10.0
NO_OBSERVATION = "-1"


class LegacyServer:
    """Accepts original-protocol connections on ``host:port`` until ``stop()``."""

    def __init__(self, mapping: Mapping, caller: Caller, host: str = "127.0.0.1", port: int = 1770):
        if not is_loopback(host):
            raise ListenRefused(f"the legacy protocol has no token: refusing to listen on {host}")
        self.mapping = mapping
        self.caller = caller
        self._stop = threading.Event()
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
            threading.Thread(target=self._serve, args=(conn, peer), daemon=True).start()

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
        except Exception as e:  # noqa: BLE001 - a caller bug must still answer the client
            log.exception("legacy %s failed", name)
            r = CallResult("error", None, time.monotonic() - t0, str(e))
        log.info("legacy %s%s -> %s %s %s", name, tuple(args), r.status, r.raw, r.detail)
        if r.status != "ok":
            return NO_OBSERVATION
        if r.raw is not None:
            return r.raw
        return r.observation or NO_OBSERVATION


def _read_request(conn: socket.socket) -> bytes:
    """Up to the NUL (or EOF), at most ``legacy.MAX_REQUEST`` bytes."""
    buf = bytearray()
    while b"\0" not in buf:
        chunk = conn.recv(legacy.MAX_REQUEST + 1 - len(buf))
        if not chunk:
            break
        buf += chunk
        if len(buf) > legacy.MAX_REQUEST:
            raise ProtocolError("too_large", f"legacy request exceeds {legacy.MAX_REQUEST} bytes")
    if not buf:
        raise ProtocolError("malformed", "empty legacy request")
    return bytes(buf)
