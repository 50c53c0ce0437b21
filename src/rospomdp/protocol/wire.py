"""The planner <-> dispatcher wire format, version 1 (standard library only).

Framing: newline-delimited JSON. Every frame is one UTF-8 JSON object on one line, at most
``MAX_FRAME`` bytes including the newline; every object carries ``"v": 1`` and ``"type"``.
A peer that receives an oversized, non-UTF-8, non-JSON or unknown frame answers with an
``error`` frame (when it can) and closes the connection: both sides then start clean.
See docs/protocol.md for the message table and the fault behaviour.
"""

from __future__ import annotations

import json
import math
import re
import select
import socket
import time
from dataclasses import dataclass
from typing import Any

PROTOCOL_VERSION = 1
#: Upper bound on one frame (bytes, newline included); larger frames are refused.
MAX_FRAME = 64 * 1024
#: Default TCP port of the dispatcher (the original ROS-POMDP used 1770 for its legacy server).
DEFAULT_PORT = 1771
LEGACY_PORT = 1770
#: Socket timeout for sends; reads wait with select() and their own deadline.
SEND_TIMEOUT = 10.0

STATUSES = ("ok", "timeout", "error", "unavailable", "cancelled", "stopped")
#: What an action argument or an action name may look like: it can end up in a ROS name.
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,127}$")
ARG_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}$")
ID_RE = re.compile(r"^[A-Za-z0-9_.:\-]{1,128}$")

#: message type -> required fields and their Python types
_SCHEMA: dict[str, dict[str, tuple[type, ...]]] = {
    "hello": {"model": (str,), "model_hash": (str,)},
    "welcome": {"server": (str,), "actions": (dict,)},
    "execute": {"id": (str,), "action": (str,), "args": (list,)},
    "result": {"id": (str,), "status": (str,)},
    "cancel": {"id": (str,)},
    "ping": {},
    "pong": {},
    "error": {"code": (str,), "detail": (str,)},
}


class ProtocolError(Exception):
    """A frame broke the protocol; ``code`` is the error code sent to the peer."""

    def __init__(self, code: str, detail: str):
        self.code = code
        self.detail = detail
        super().__init__(f"{code}: {detail}")


class FrameTooLarge(ProtocolError):
    def __init__(self, size: int, limit: int):
        super().__init__(
            "too_large", f"frame of at least {size} bytes exceeds the {limit}-byte cap"
        )


class ConnectionClosed(Exception):
    """The peer closed the connection (cleanly or not)."""


def encode(msg: dict[str, Any], limit: int = MAX_FRAME) -> bytes:
    """One frame for ``msg`` (adds ``v``); raises FrameTooLarge rather than send an oversized one."""
    body = dict(msg)
    body["v"] = PROTOCOL_VERSION
    data = json.dumps(body, separators=(",", ":"), ensure_ascii=True, allow_nan=False).encode()
    data += b"\n"
    if len(data) > limit:
        raise FrameTooLarge(len(data), limit)
    return data


def decode(line: bytes) -> dict[str, Any]:
    """Parse and validate one frame (without its newline) into a message dict."""
    try:
        msg = json.loads(line.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError as e:
        raise ProtocolError("malformed", f"frame is not UTF-8: {e}") from None
    except ValueError as e:
        raise ProtocolError("malformed", f"frame is not JSON: {e}") from None
    if not isinstance(msg, dict):
        raise ProtocolError("malformed", f"frame is a JSON {type(msg).__name__}, not an object")
    v = msg.get("v")
    if v != PROTOCOL_VERSION:
        raise ProtocolError(
            "version",
            f"protocol version {v!r} is not supported (this side speaks {PROTOCOL_VERSION})",
        )
    kind = msg.get("type")
    if kind not in _SCHEMA:
        raise ProtocolError(
            "malformed", f"unknown message type {kind!r}; expected one of {sorted(_SCHEMA)}"
        )
    for name, types in _SCHEMA[kind].items():
        if not isinstance(msg.get(name), types):
            want = "/".join(t.__name__ for t in types)
            raise ProtocolError("malformed", f"'{kind}' needs field '{name}' of type {want}")
    if kind == "execute":
        _check_execute(msg)
    if kind == "result":
        _check_result(msg)
    return msg


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not JSON")


def _check_execute(msg: dict[str, Any]) -> None:
    if not ID_RE.match(msg["id"]):
        raise ProtocolError(
            "malformed", f"request id {msg['id'][:40]!r} is not [A-Za-z0-9_.:-]{{1,128}}"
        )
    if not all(isinstance(a, str) for a in msg["args"]):
        raise ProtocolError("malformed", "execute 'args' must be a list of strings")
    t = msg.get("timeout")
    if t is not None and (
        isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or t <= 0
    ):
        raise ProtocolError("malformed", f"execute 'timeout' must be a positive number, got {t!r}")


def _check_result(msg: dict[str, Any]) -> None:
    if msg["status"] not in STATUSES:
        raise ProtocolError(
            "malformed", f"result status {msg['status']!r} is not one of {STATUSES}"
        )
    obs = msg.get("observation")
    if obs is not None and not isinstance(obs, str):
        raise ProtocolError("malformed", "result 'observation' must be a string or null")
    d = msg.get("duration", 0.0)
    if isinstance(d, bool) or not isinstance(d, int | float) or not math.isfinite(d) or d < 0:
        raise ProtocolError("malformed", f"result 'duration' must be a number >= 0, got {d!r}")
    if not isinstance(msg.get("detail", ""), str):
        raise ProtocolError("malformed", "result 'detail' must be a string")


def result_msg(
    rid: str,
    status: str,
    observation: str | None = None,
    duration: float = 0.0,
    detail: str = "",
    **extra: Any,
) -> dict[str, Any]:
    """A ``result`` message; ``detail`` is trimmed so the frame always fits the cap."""
    return {
        "type": "result",
        "id": rid,
        "status": status,
        "observation": observation,
        "duration": round(float(duration), 6),
        "detail": detail[:4000],
        **extra,
    }


def error_msg(code: str, detail: str, **extra: Any) -> dict[str, Any]:
    return {"type": "error", "code": code, "detail": detail[:4000], **extra}


@dataclass
class FrameReader:
    """Reads newline-delimited frames from a socket with a size cap and a deadline per read.

    Reads use select(), so the socket's timeout (shared with the sending thread) is untouched.
    """

    sock: socket.socket
    limit: int = MAX_FRAME

    def __post_init__(self) -> None:
        self._buf = bytearray()

    def read(self, timeout: float | None) -> dict[str, Any] | None:
        """The next message, or None if ``timeout`` passed first; raises on EOF or a bad frame."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            nl = self._buf.find(b"\n")
            if nl >= 0:
                line = bytes(self._buf[:nl])
                del self._buf[: nl + 1]
                if nl + 1 > self.limit:
                    raise FrameTooLarge(nl + 1, self.limit)
                return decode(line.rstrip(b"\r"))
            if len(self._buf) >= self.limit:
                raise FrameTooLarge(len(self._buf), self.limit)
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                ready, _, _ = select.select([self.sock], [], [], left)
                if not ready:
                    return None
                chunk = self.sock.recv(min(65536, self.limit + 1 - len(self._buf)))
            except TimeoutError:
                return None
            except (OSError, ValueError) as e:
                raise ConnectionClosed(f"connection lost: {e}") from None
            if not chunk:
                raise ConnectionClosed("peer closed the connection")
            self._buf += chunk


def send(sock: socket.socket, msg: dict[str, Any], limit: int = MAX_FRAME) -> None:
    """Send one frame; the socket's own timeout (set once, see ``SEND_TIMEOUT``) bounds it.

    Raises ConnectionClosed if the socket is gone or the peer stopped reading.
    """
    data = encode(msg, limit)
    try:
        sock.sendall(data)
    except OSError as e:
        raise ConnectionClosed(f"send failed: {e}") from None
