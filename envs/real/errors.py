"""One exception hierarchy for the real-robot backend (Pioneer 3-DX / ARCOS and SICK LMS100).

::

    RealRobotError
    +-- ProtocolError      corrupt packet / telegram; the offending bytes are shown in hex
    +-- DeviceError        the device refused a request (SOPAS ``sFA`` code with its meaning,
    |   |                  negative answers such as a refused login)
    |   +-- DeviceNotReady the LMS100 did not reach state 7 (measuring) in time
    +-- ConnectionLost     link closed, timed out or silent for too long
    |   +-- HandshakeError the robot did not complete SYNC0/1/2 + OPEN
    |   +-- ScanTimeout    no scan within a few periods and reconnecting did not help
    +-- ReadTimeout        nothing arrived within the caller's timeout (link not yet lost);
    |                      also a ``TimeoutError``
    +-- OdometryError      the robot's odometry jumped implausibly far within one env step

Library code raises only these (plus ``ValueError`` for bad arguments from the caller).
"""

from __future__ import annotations

__all__ = [
    "SOPAS_ERROR_CODES",
    "ConnectionLost",
    "DeviceError",
    "DeviceNotReady",
    "HandshakeError",
    "OdometryError",
    "ProtocolError",
    "ReadTimeout",
    "RealRobotError",
    "ScanTimeout",
    "hexdump",
]

#: Meaning of the SOPAS ``sFA`` error codes (PROTOCOLS.md, "Commands" table).
SOPAS_ERROR_CODES: dict[int, str] = {
    1: "access denied",
    2: "unknown method index",
    3: "unknown variable index",
    4: "local condition failed",
    5: "invalid data",
    6: "unknown error",
    7: "buffer overflow",
    8: "buffer underflow",
    9: "unknown type",
    10: "write access denied",
    11: "unknown command for name server",
    12: "unknown CoLa command",
    13: "server busy",
    14: "flex out of bounds",
    15: "unknown event",
    16: "CoLa-A value overflow",
    17: "CoLa-A invalid character",
    18: "no message",
    19: "no answer message",
    20: "internal error",
}

_HEX_LIMIT = 96  # bytes shown in a message; longer data is elided in the middle


def hexdump(data: bytes | bytearray | memoryview, limit: int = _HEX_LIMIT) -> str:
    """Space-separated hex of ``data``; the middle is elided beyond ``limit`` bytes."""
    b = bytes(data)
    if len(b) <= limit:
        return b.hex(" ")
    head = b[: limit // 2].hex(" ")
    tail = b[-(limit // 4) :].hex(" ")
    return f"{head} ... ({len(b) - limit // 2 - limit // 4} bytes) ... {tail}"


class RealRobotError(Exception):
    """Base class of every error raised by ``acslam_gym.envs.real``."""


class ProtocolError(RealRobotError):
    """A corrupt or unexpected packet/telegram.

    ``data`` holds the offending bytes; the message shows them in hex, with ``offset`` (the
    position where decoding failed) when known.
    """

    def __init__(self, message: str, data: bytes | bytearray | memoryview = b"",
                 offset: int | None = None) -> None:
        self.data = bytes(data)
        self.offset = offset
        self.reason = message
        text = message
        if offset is not None:
            text += f" (at byte {offset})"
        if self.data:
            text += f"; {len(self.data)} bytes: {hexdump(self.data)}"
        super().__init__(text)


class DeviceError(RealRobotError):
    """The device answered, but refused or failed the request.

    ``code`` is the SOPAS ``sFA`` error code (``None`` for negative answers such as
    ``sAN SetAccessMode 0``), ``meaning`` its text from :data:`SOPAS_ERROR_CODES`, ``request``
    the request that failed.
    """

    def __init__(self, message: str, code: int | None = None, request: str | None = None) -> None:
        self.code = code
        self.meaning = None if code is None else SOPAS_ERROR_CODES.get(code, "unknown error code")
        self.request = request
        text = message
        if code is not None:
            text += f" [sFA {code}: {self.meaning}]"
        if request:
            text += f" (request: {request})"
        super().__init__(text)

    @classmethod
    def from_sfa(cls, code: int, request: str | None = None) -> DeviceError:
        """Build the error for an ``sFA <code>`` answer."""
        return cls("device returned an error", code=code, request=request)


class DeviceNotReady(DeviceError):
    """The LMS100 did not reach state 7 (measuring); ``states`` lists what it reported."""

    def __init__(self, message: str, states: list[tuple[int, str]] | None = None) -> None:
        self.states = list(states or [])
        super().__init__(message)


class ConnectionLost(RealRobotError):
    """The link closed, a transfer timed out, or the device went silent for too long."""


class HandshakeError(ConnectionLost):
    """The Pioneer did not complete the SYNC0/SYNC1/SYNC2 + OPEN handshake."""


class ScanTimeout(ConnectionLost):
    """No LMS scan arrived within the stale limit, and reconnecting did not bring it back."""


class ReadTimeout(RealRobotError, TimeoutError):
    """Nothing arrived within the timeout the caller asked for; the link may still be fine."""


class OdometryError(RealRobotError):
    """The odometry increment of one env step exceeds what the robot can physically drive
    (a corrupt SIP stream or a position counter reset the client did not see)."""
