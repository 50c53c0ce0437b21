"""rospomdp.protocol: the planner <-> dispatcher wire format (standard library only).

``wire`` is protocol version 1 (newline-delimited JSON, size-capped); ``legacy`` speaks the
original ROS-POMDP text protocol. See docs/protocol.md.
"""

from rospomdp.protocol.wire import (
    DEFAULT_PORT,
    MAX_FRAME,
    PROTOCOL_VERSION,
    ConnectionClosed,
    FrameReader,
    FrameTooLarge,
    ProtocolError,
)

__all__ = [
    "DEFAULT_PORT",
    "MAX_FRAME",
    "PROTOCOL_VERSION",
    "ConnectionClosed",
    "FrameReader",
    "FrameTooLarge",
    "ProtocolError",
]
