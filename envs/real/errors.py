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
    |   +-- NoAnswer       the LMS100 did not answer a request in time
    |   +-- DeviceUnreachable  a device could not be reached when connecting; which device,
    |       |              where, and why:
    |       +-- PortNotFound          no such serial port
    |       +-- PortPermissionDenied  the serial port is not accessible to this user
    |       +-- PortBusy              another process holds the serial port
    |       +-- NotASerialPort        the path exists but is not a serial device
    |       +-- ConnectionRefused     nothing listens at the TCP host:port
    |       +-- ConnectTimeout        no reply to the connection in time
    |       +-- HostNotFound          the host name does not resolve
    |       +-- HostUnreachable       no route to the host
    +-- ReadTimeout        nothing arrived within the caller's timeout (link not yet lost);
    |                      also a ``TimeoutError``
    +-- OdometryError      the robot's odometry jumped implausibly far within one env step

Library code raises only these (plus ``ValueError`` for bad arguments from the caller).
"""

from __future__ import annotations

import errno
import socket

__all__ = [
    "SOPAS_ERROR_CODES",
    "ConnectionLost",
    "ConnectionRefused",
    "ConnectTimeout",
    "DeviceError",
    "DeviceNotReady",
    "DeviceUnreachable",
    "HandshakeError",
    "HostNotFound",
    "HostUnreachable",
    "NoAnswer",
    "NotASerialPort",
    "PortBusy",
    "PortNotFound",
    "PortPermissionDenied",
    "OdometryError",
    "ProtocolError",
    "ReadTimeout",
    "RealRobotError",
    "ScanTimeout",
    "connect_error",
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


class NoAnswer(ConnectionLost):
    """The LMS100 is connected but did not answer a request within the timeout."""


class DeviceUnreachable(ConnectionLost):
    """A device could not be reached when connecting.

    Attributes: ``device`` (e.g. ``"robot (Pioneer 3-DX, ARCOS)"``), ``address`` (the serial
    port, ``socket://`` URL or ``host:port``), ``reason`` (a short phrase: the subclass's),
    ``detail`` (the operating system's message).
    """

    reason = "cannot connect"
    hint = ""

    def __init__(self, device: str, address: str, detail: str = "") -> None:
        self.device = device
        self.address = address
        self.detail = detail
        text = f"{device} at {address!r} did not answer: {self.reason}"
        if detail:
            text += f" ({detail})"
        if self.hint:
            text += f"; {self.hint}"
        super().__init__(text)


class PortNotFound(DeviceUnreachable):
    """No serial device at that path."""

    reason = "no such port"
    hint = "check the cable and the device name (ls /dev/ttyUSB* /dev/ttyACM*)"


class PortPermissionDenied(DeviceUnreachable):
    """The serial device exists but this user may not open it."""

    reason = "permission denied"
    hint = ("add the user to the group owning the port (on most Linux systems: "
            "sudo usermod -aG dialout $USER, then log in again)")


class PortBusy(DeviceUnreachable):
    """Another process holds the serial device."""

    reason = "port busy"
    hint = "another program has the port open (fuser <port> shows which)"


class NotASerialPort(DeviceUnreachable):
    """The path exists but is not a serial (tty) device."""

    reason = "not a serial port"
    hint = "give the robot's serial device (e.g. /dev/ttyUSB0) or socket://host:port"


class ConnectionRefused(DeviceUnreachable):
    """Nothing listens at the TCP host:port."""

    reason = "connection refused"
    hint = ("nothing listens at that port: is the device on and the port right (LMS100: "
            "2111 CoLa-A, 2112 CoLa-B; the Pioneer simulator: 8101)?")


class ConnectTimeout(DeviceUnreachable):
    """No reply to the connection within the timeout."""

    reason = "timeout"
    hint = ("no reply in time: check power, cable and address (the LMS100's factory address "
            "is 192.168.0.1, on a 255.255.255.0 subnet)")


class HostNotFound(DeviceUnreachable):
    """The host name does not resolve."""

    reason = "unknown host"
    hint = "the name does not resolve; give the device's IP address"


class HostUnreachable(DeviceUnreachable):
    """No route to the host (wrong subnet, cable unplugged)."""

    reason = "host unreachable"
    hint = "no route to it: is this machine on the device's subnet?"


_ERRNO_CLASSES: dict[int, type[DeviceUnreachable]] = {
    errno.ENOENT: PortNotFound,
    errno.ENODEV: PortNotFound,
    errno.ENXIO: PortNotFound,
    errno.EACCES: PortPermissionDenied,
    errno.EPERM: PortPermissionDenied,
    errno.EBUSY: PortBusy,
    errno.ENOTTY: NotASerialPort,
    errno.ECONNREFUSED: ConnectionRefused,
    errno.ETIMEDOUT: ConnectTimeout,
    errno.EHOSTUNREACH: HostUnreachable,
    errno.ENETUNREACH: HostUnreachable,
}


def _chain(exc: BaseException):
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def _errno_of(exc: BaseException) -> int | None:
    code = getattr(exc, "errno", None)
    if isinstance(code, int):
        return code
    # termios.error and pyserial's re-raises carry (errno, text) in args
    if exc.args and isinstance(exc.args[0], int) and not isinstance(exc.args[0], bool):
        return exc.args[0]
    return None


def connect_error(device: str, address: str, exc: BaseException) -> DeviceUnreachable:
    """The :class:`DeviceUnreachable` subclass for an exception raised while opening a link
    (``OSError`` from a socket, pyserial's ``SerialException``, ``termios.error``): the
    exception, its cause and context are searched for a known errno or socket error."""
    cls: type[DeviceUnreachable] = DeviceUnreachable
    for e in _chain(exc):
        if isinstance(e, socket.gaierror):
            cls = HostNotFound
            break
        if isinstance(e, TimeoutError):
            cls = ConnectTimeout
            break
        code = _errno_of(e)
        if code in _ERRNO_CLASSES:
            cls = _ERRNO_CLASSES[code]
            break
    detail = str(exc.__context__ or exc) if type(exc).__name__ == "SerialException" else str(exc)
    return cls(device, address, detail)
