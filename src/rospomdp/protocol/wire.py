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
#: Deepest JSON nesting a frame may have (real frames nest 3 levels).
MAX_DEPTH = 16
#: Longest integer literal (digits) a frame may carry; larger ones are refused, not converted.
MAX_INT_DIGITS = 18
#: Largest timeout or duration (seconds) a frame may carry: a day.
MAX_SECONDS = 86400.0

STATUSES = ("ok", "timeout", "error", "unavailable", "cancelled", "stopped")
#: monitoring events a result may carry (``monitor``): the skill ran past its PLP runtime
#: quantile and was stopped; its progress measure stopped changing
MONITOR_EVENTS = ("runtime_overrun", "stalled")
MAX_EVENTS = 16
#: What an action argument or an action name may look like: it can end up in a ROS name.
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,127}$")
ARG_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}$")
ID_RE = re.compile(r"^[A-Za-z0-9_.:\-]{1,128}$")

#: message type -> required fields and their Python types
_SCHEMA: dict[str, dict[str, tuple[type, ...]]] = {
    "hello": {"model": (str,), "model_hash": (str,)},
    "welcome": {"server": (str,), "actions": (dict,), "limits": (dict,)},
    "execute": {"id": (str,), "action": (str,), "args": (list,)},
    "result": {"id": (str,), "status": (str,), "duration": (int, float)},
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
    _check_depth(line)
    try:
        msg = json.loads(
            line.decode("utf-8"),
            parse_constant=_no_constant,
            parse_int=_bounded_int,
            parse_float=_finite_float,
        )
    except UnicodeDecodeError as e:
        raise ProtocolError("malformed", f"frame is not UTF-8: {e}") from None
    except (ValueError, RecursionError) as e:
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
    for name in ("id",):
        if name in msg and not (isinstance(msg[name], str) and ID_RE.match(msg[name])):
            raise ProtocolError(
                "malformed", f"request id {str(msg[name])[:40]!r} is not [A-Za-z0-9_.:-]{{1,128}}"
            )
    check = _CHECKS.get(kind)
    if check is not None:
        check(msg)
    return msg


_OPEN = re.compile(rb'[\[{]|"(?:[^"\\]|\\.)*"|[\]}]')


def _check_depth(line: bytes) -> None:
    """Refuse a frame nested deeper than ``MAX_DEPTH`` before the JSON parser sees it (a
    60,000-deep ``[[[`` would otherwise exhaust the parser's recursion)."""
    if line.count(b"[") + line.count(b"{") <= MAX_DEPTH:
        return
    depth = 0
    for m in _OPEN.finditer(line):
        c = m.group()[:1]
        if c in (b"[", b"{"):
            depth += 1
            if depth > MAX_DEPTH:
                raise ProtocolError("malformed", f"frame is nested deeper than {MAX_DEPTH} levels")
        elif c in (b"]", b"}"):
            depth -= 1


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not JSON")


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"integer of {len(text)} digits exceeds {MAX_INT_DIGITS}")
    return int(text)


def _finite_float(text: str) -> float:
    x = float(text)
    if not math.isfinite(x):
        raise ValueError(f"number {text[:40]} is not a finite double")
    return x


def _seconds(x: Any) -> bool:
    """A finite number of seconds in [0, MAX_SECONDS] (not a bool)."""
    return (
        not isinstance(x, bool)
        and isinstance(x, int | float)
        and math.isfinite(x)
        and 0 <= x <= MAX_SECONDS
    )


def _check_hello(msg: dict[str, Any]) -> None:
    for name in ("token", "client"):
        if name in msg and not isinstance(msg[name], str):
            raise ProtocolError("malformed", f"hello '{name}' must be a string")
    objs = msg.get("objects")
    if objs is not None and not (
        isinstance(objs, dict)
        and all(isinstance(v, list) and all(isinstance(o, str) for o in v) for v in objs.values())
    ):
        raise ProtocolError("malformed", "hello 'objects' must map type names to lists of names")


def _check_welcome(msg: dict[str, Any]) -> None:
    for name, params in msg["actions"].items():
        if not isinstance(params, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p)
            for p in params
        ):
            raise ProtocolError(
                "malformed", f"welcome 'actions' of {name!r} must be a list of [param, type]"
            )
    for name, lim in msg["limits"].items():
        if not (isinstance(lim, list) and len(lim) == 2 and all(_seconds(x) for x in lim)):
            raise ProtocolError(
                "malformed",
                f"welcome 'limits' of {str(name)[:40]!r} must be [timeout, wait] in seconds "
                f"(0..{MAX_SECONDS:g}), got {str(lim)[:60]}",
            )


def _check_execute(msg: dict[str, Any]) -> None:
    if not all(isinstance(a, str) for a in msg["args"]):
        raise ProtocolError("malformed", "execute 'args' must be a list of strings")
    t = msg.get("timeout")
    if t is not None and (not _seconds(t) or t <= 0):
        raise ProtocolError(
            "malformed",
            f"execute 'timeout' must be a number of seconds in (0, {MAX_SECONDS:g}], "
            f"got {str(t)[:40]}",
        )


def _check_result(msg: dict[str, Any]) -> None:
    if msg["status"] not in STATUSES:
        raise ProtocolError(
            "malformed", f"result status {msg['status']!r} is not one of {STATUSES}"
        )
    obs = msg.get("observation")
    if obs is not None and not isinstance(obs, str):
        raise ProtocolError("malformed", "result 'observation' must be a string or null")
    d = msg["duration"]
    if not _seconds(d):
        raise ProtocolError(
            "malformed", f"result 'duration' must be seconds in 0..{MAX_SECONDS:g}, got {d!r}"
        )
    if not isinstance(msg.get("detail", ""), str):
        raise ProtocolError("malformed", "result 'detail' must be a string")
    for flag in ("replayed", "refused", "interrupted", "recovered"):
        if flag in msg and not isinstance(msg[flag], bool):
            raise ProtocolError("malformed", f"result '{flag}' must be true or false")
    if "retry_after" in msg and not _seconds(msg["retry_after"]):
        raise ProtocolError("malformed", "result 'retry_after' must be seconds")
    if "raw" in msg and not isinstance(msg["raw"], str):
        raise ProtocolError("malformed", "result 'raw' must be a string")
    fb = msg.get("feedback", 0)
    if isinstance(fb, bool) or not isinstance(fb, int) or fb < 0:
        raise ProtocolError("malformed", "result 'feedback' must be a count (integer >= 0)")
    if "progress" in msg and not isinstance(msg["progress"], str):
        raise ProtocolError("malformed", "result 'progress' must be a string")
    mon = msg.get("monitor", [])
    if not (
        isinstance(mon, list)
        and len(mon) <= MAX_EVENTS
        and all(
            isinstance(e, dict)
            and e.get("event") in MONITOR_EVENTS
            and isinstance(e.get("detail", ""), str)
            for e in mon
        )
    ):
        raise ProtocolError(
            "malformed",
            f"result 'monitor' must be a list of at most {MAX_EVENTS} objects whose 'event' "
            f"is one of {MONITOR_EVENTS}",
        )


_CHECKS = {
    "hello": _check_hello,
    "welcome": _check_welcome,
    "execute": _check_execute,
    "result": _check_result,
}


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
