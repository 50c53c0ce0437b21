"""The original ROS-POMDP solver <-> dispatcher protocol, so an unchanged dispatcher still works.

One TCP connection per action. The client sends ``name,arg1,arg2,...\\0`` (ASCII); the server
answers ``name:value`` (several ``name:value`` pairs may be joined by ``,``), then closes the
connection. There is no version, no id, no timeout and no size field: this module adds a
deadline and a size cap on the client side only, as the original ROS-POMDP dispatcher frames it.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Sequence

from rospomdp.protocol.wire import ARG_RE, NAME_RE, ProtocolError

#: The original dispatcher read requests with recv(1024).
MAX_REQUEST = 1024
MAX_RESPONSE = 64 * 1024


def encode_request(name: str, args: Sequence[str]) -> bytes:
    """``name,a1,a2\\0``; names and args must be plain identifiers (the format has no quoting)."""
    if not NAME_RE.match(name):
        raise ProtocolError("refused", f"action name {name!r} cannot be sent in legacy mode")
    for a in args:
        if not ARG_RE.match(a):
            raise ProtocolError("refused", f"argument {a!r} cannot be sent in legacy mode")
    data = ",".join((name, *args)).encode("ascii") + b"\0"
    if len(data) > MAX_REQUEST:
        raise ProtocolError(
            "too_large", f"legacy request of {len(data)} bytes exceeds {MAX_REQUEST}"
        )
    return data


def parse_request(data: bytes) -> tuple[str, list[str]]:
    """What the original dispatcher did: split on ',' and strip non-printables from each part."""
    text = data.decode("ascii", errors="replace")
    parts = ["".join(ch for ch in p if ch.isprintable()).strip() for p in text.split(",")]
    if not parts or not parts[0]:
        raise ProtocolError("malformed", "empty legacy request")
    return parts[0], parts[1:]


def parse_response(data: bytes, name: str) -> str:
    """The value for ``name`` in ``name:value[,name:value...]`` (the text after the first ':')."""
    try:
        text = data.decode("ascii").strip().strip("\0")
    except UnicodeDecodeError:
        raise ProtocolError("malformed", f"legacy response is not ASCII: {data[:60]!r}") from None
    pairs = {}
    for part in text.split(","):
        if ":" not in part:
            raise ProtocolError("malformed", f"legacy response {text[:80]!r} is not 'name:value'")
        k, v = part.split(":", 1)
        pairs[k.strip()] = v.strip()
    if name not in pairs:
        if len(pairs) == 1:  # the original solver accepted any single pair
            return next(iter(pairs.values()))
        raise ProtocolError("malformed", f"legacy response {text[:80]!r} has no value for {name!r}")
    return pairs[name]


class AnswerLost(Exception):
    """The request was sent (the server may have acted on it) but no usable answer came back:
    the original protocol has no request id, so it cannot be asked again safely."""


def call(host: str, port: int, name: str, args: Sequence[str], timeout: float) -> str:
    """Send one action, read the answer until the server closes; bounded by ``timeout``.

    Raises ConnectionRefusedError/OSError if the server could not be reached (nothing was
    sent), and AnswerLost (with the cause: a timeout, a dropped connection, an oversized or
    malformed response) once the request may have gone out.
    """
    request = encode_request(name, args)
    deadline = time.monotonic() + timeout
    with socket.create_connection((host, port), timeout=max(0.01, timeout)) as s:
        try:
            return _exchange(s, request, name, timeout, deadline)
        except (OSError, ProtocolError) as e:
            raise AnswerLost(str(e) or type(e).__name__) from e


def _exchange(s: socket.socket, request: bytes, name: str, timeout: float, deadline: float) -> str:
    s.sendall(request)
    buf = bytearray()
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"no legacy response within {timeout:g} s")
        s.settimeout(left)
        chunk = s.recv(4096)
        if not chunk:
            break
        buf += chunk
        if len(buf) > MAX_RESPONSE:
            raise ProtocolError("too_large", f"legacy response exceeds {MAX_RESPONSE} bytes")
    return parse_response(bytes(buf), name)


def decode_value(value: str, symbols: Sequence[str] | None) -> str | None:
    """Map a legacy result value to an observation symbol, or None when it carries none.

    Accepted, in order: ``invalid``/``invalid action``; a symbol of the action itself; a number
    ``i`` = the action's ``i``-th symbol (the original ``obsrv_<name>`` integers: Achieve 0 =
    failure, 1 = success; Observe 0 = failure, 1 = observed_false, 2 = observed_true); and the
    original words ``true``/``false``/``success_true``/``success_false``.
    ``""`` and ``-1`` meant "no observation" upstream and give None.
    """
    v = value.strip()
    low = v.lower()
    if low in ("invalid", "invalid action", "invalid_action"):
        return "invalid"
    if low in ("", "-1"):
        return None
    if symbols is not None and v in symbols:
        return v
    if symbols is not None and low.isdigit():
        i = int(low)
        return symbols[i] if i < len(symbols) else v
    words = {
        "true": "success",
        "false": "failure",
        "success_true": "observed_true",
        "success_false": "observed_false",
    }
    return words.get(low, v)
