"""ARCOS protocol (Pioneer 3-DX): packet codec, streaming buffer, SIP parsing and a client.

Wire format (PROTOCOLS.md, "Pioneer 3-DX (ARCOS)")::

    FA FB | N | payload (N-2 bytes: command number or packet type, then LE args) | CK_hi CK_lo

``N`` counts the bytes after it including the two checksum bytes (2 <= N <= 249). The checksum
adds the payload as big-endian 16-bit words into a 16-bit sum; an odd last byte is XORed into
the low byte. Integer arguments are ``0x3B`` + u16 LE (positive) or ``0x1B`` + u16 LE of the
absolute value (negative); strings are ``0x2B`` + length byte + bytes.

The client (:class:`ArcosClient`) keeps the link alive from a **background thread**: the thread
reads every byte, parses SIPs, sends ``PULSE`` whenever nothing was sent for
``keepalive_interval`` (default 0.4 s, must be <= 0.5 s), zeroes the velocity when
:meth:`ArcosClient.set_velocity` has not been called for ``command_timeout`` (default 2 s; the
thread would otherwise keep the robot's watchdog fed while the caller hangs) and declares the
connection lost after ``sip_silence_timeout`` (default 8 s) without a SIP.
"""

from __future__ import annotations

import collections
import logging
import math
import socket
import struct
import threading
import time
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import Any

from acslam_gym.angles import wrap_angle

from .errors import (
    ConnectionLost,
    HandshakeError,
    ProtocolError,
    ReadTimeout,
    RealRobotError,
    connect_error,
)

__all__ = [
    "ARG_INT",
    "ARG_NEG_INT",
    "ARG_STRING",
    "MAX_COUNT",
    "MIN_COUNT",
    "P3DX_SH",
    "RESET_PACKET_TYPE",
    "SIP",
    "SIP_TYPES",
    "SYNC2_REPLY_TYPE",
    "ArcosBuffer",
    "ArcosClient",
    "ArcosPacket",
    "Command",
    "CommandPacket",
    "PoseUnwrapper",
    "RobotIdentity",
    "RobotParams",
    "checksum",
    "decode_command",
    "decode_packet",
    "encode_command",
    "encode_packet",
    "encode_sip",
    "encode_sync2_reply",
    "encode_vel2",
    "parse_sip",
    "parse_sync2",
]

log = logging.getLogger(__name__)

SYNC_HEADER = b"\xfa\xfb"
MIN_COUNT = 2
MAX_COUNT = 249
MAX_PACKET_BYTES = MAX_COUNT + 3
ARG_INT = 0x3B
ARG_NEG_INT = 0x1B
ARG_STRING = 0x2B
SIP_TYPES = (0x32, 0x33)  # standard SIP, robot stopped / moving
SYNC2_REPLY_TYPE = 0x02
RESET_PACKET_TYPE = 0xFF  # the microcontroller reset


class Command(IntEnum):
    """Client command numbers (PROTOCOLS.md, "Commands")."""

    PULSE = 0
    SYNC0 = 0
    OPEN = 1
    SYNC1 = 1
    CLOSE = 2
    SYNC2 = 2
    ENABLE = 4
    SETA = 5
    SETV = 6
    SETO = 7
    MOVE = 8
    ROTATE = 9
    SETRV = 10
    VEL = 11
    HEAD = 12
    DHEAD = 13
    CONFIG = 18
    ENCODER = 19
    RVEL = 21
    SETRA = 23
    SONAR = 28
    STOP = 29
    VEL2 = 32
    HOSTBAUD = 50
    E_STOP = 55


# --------------------------------------------------------------------------------------------
# packet codec


def checksum(payload: bytes | bytearray | memoryview) -> int:
    """ARCOS checksum of ``payload`` (the bytes after the count byte, checksum excluded)."""
    n = len(payload)
    even = n - (n & 1)
    s = sum(struct.unpack_from(f">{even // 2}H", payload)) & 0xFFFF if even else 0
    if n & 1:
        s ^= payload[n - 1]
    return s


def encode_packet(payload: bytes) -> bytes:
    """Frame ``payload`` (command/type byte + arguments) as ``FA FB N payload CK``."""
    payload = bytes(payload)
    if not 1 <= len(payload) <= MAX_COUNT - 2:
        raise ValueError(
            f"ARCOS payload must be 1..{MAX_COUNT - 2} bytes, got {len(payload)} bytes")
    return SYNC_HEADER + bytes([len(payload) + 2]) + payload + checksum(payload).to_bytes(2, "big")


def _int_arg(value: int) -> bytes:
    value = int(value)
    if not -0xFFFF <= value <= 0xFFFF:
        raise ValueError(f"ARCOS integer argument must be in -65535..65535, got {value}")
    kind = ARG_NEG_INT if value < 0 else ARG_INT
    return bytes([kind]) + abs(value).to_bytes(2, "little")


def encode_command(cmd: int, arg: int | str | bytes | None = None) -> bytes:
    """Encode a client command with no argument, an integer (signed) or a string argument."""
    cmd = int(cmd)
    if not 0 <= cmd <= 255:
        raise ValueError(f"ARCOS command number must be 0..255, got {cmd}")
    if arg is None:
        return encode_packet(bytes([cmd]))
    if isinstance(arg, (str, bytes, bytearray)):
        raw = arg.encode("latin-1") if isinstance(arg, str) else bytes(arg)
        if len(raw) > 200:
            raise ValueError(f"ARCOS string argument too long: {len(raw)} bytes (max 200)")
        return encode_packet(bytes([cmd, ARG_STRING, len(raw)]) + raw)
    if isinstance(arg, bool) or not isinstance(arg, int):
        raise ValueError(f"ARCOS argument must be int, str, bytes or None, got {arg!r}")
    return encode_packet(bytes([cmd]) + _int_arg(arg))


def encode_vel2(left: int, right: int) -> bytes:
    """VEL2: left/right wheel speeds as signed bytes (units of 20 mm/s on a P3-DX)."""
    for name, v in (("left", left), ("right", right)):
        if not -128 <= int(v) <= 127:
            raise ValueError(f"VEL2 {name} must be a signed byte (-128..127), got {v}")
    combined = ((int(left) & 0xFF) << 8) | (int(right) & 0xFF)
    if combined >= 0x8000:
        combined -= 0x10000
    return encode_command(Command.VEL2, combined)


@dataclass(frozen=True)
class ArcosPacket:
    """One checked ARCOS packet. ``payload`` = type/command byte + data (no header/checksum)."""

    payload: bytes

    @property
    def type(self) -> int | None:
        """Packet type (server) or command number (client); ``None`` for an empty packet."""
        return self.payload[0] if self.payload else None

    @property
    def data(self) -> bytes:
        """The bytes after the type byte."""
        return self.payload[1:]

    def to_bytes(self) -> bytes:
        """The whole framed packet."""
        return SYNC_HEADER + bytes([len(self.payload) + 2]) + self.payload + checksum(
            self.payload).to_bytes(2, "big")


def decode_packet(frame: bytes | bytearray) -> ArcosPacket:
    """Decode exactly one whole packet; raise :class:`ProtocolError` on any defect."""
    frame = bytes(frame)
    if len(frame) < 5 or frame[:2] != SYNC_HEADER:
        raise ProtocolError("ARCOS packet must start with FA FB and be >= 5 bytes", frame)
    n = frame[2]
    if not MIN_COUNT <= n <= MAX_COUNT:
        raise ProtocolError(f"ARCOS count byte {n} outside {MIN_COUNT}..{MAX_COUNT}", frame, 2)
    if len(frame) != n + 3:
        raise ProtocolError(f"ARCOS count byte says {n + 3} bytes, got {len(frame)}", frame)
    payload = frame[3:-2]
    got = int.from_bytes(frame[-2:], "big")
    want = checksum(payload)
    if got != want:
        raise ProtocolError(f"ARCOS checksum {got:04x} != computed {want:04x}", frame)
    return ArcosPacket(payload)


@dataclass(frozen=True)
class CommandPacket:
    """A decoded client command: number, argument (int, bytes or None) and argument type."""

    cmd: int
    arg: int | bytes | None
    arg_type: int | None


def decode_command(packet: ArcosPacket) -> CommandPacket:
    """Decode a client command packet (used by the emulator)."""
    p = packet.payload
    if not p:
        raise ProtocolError("empty ARCOS command packet", packet.to_bytes())
    if len(p) == 1:
        return CommandPacket(p[0], None, None)
    kind = p[1]
    if kind in (ARG_INT, ARG_NEG_INT):
        if len(p) != 4:
            raise ProtocolError("ARCOS int argument must be 2 bytes", packet.to_bytes())
        v = int.from_bytes(p[2:4], "little")
        return CommandPacket(p[0], -v if kind == ARG_NEG_INT else v, kind)
    if kind == ARG_STRING:
        if len(p) < 3 or len(p) != 3 + p[2]:
            raise ProtocolError("ARCOS string argument length mismatch", packet.to_bytes())
        return CommandPacket(p[0], p[3:], kind)
    raise ProtocolError(f"unknown ARCOS argument type 0x{kind:02x}", packet.to_bytes(), 4)


class ArcosBuffer:
    """Streaming packet splitter: feed it bytes, get checked packets back.

    Resynchronises on ``FA FB`` after garbage, drops (and counts) packets with a bad checksum
    or a count byte outside 2..249, and keeps at most one partial packet. When the packet at
    the head is still incomplete but a complete, valid packet starts later in the buffer (the
    head was a false ``FA FB`` in garbage), the head is dropped at once instead of stalling
    the stream for up to 249 bytes.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.packets = 0
        self.bad_checksums = 0
        self.bad_lengths = 0
        self.garbage_bytes = 0

    def __len__(self) -> int:
        return len(self._buf)

    def clear(self) -> None:
        """Forget buffered bytes."""
        self._buf.clear()

    def feed(self, data: bytes | bytearray | memoryview) -> list[ArcosPacket]:
        """Append ``data`` and return every complete valid packet now available."""
        self._buf += data
        out: list[ArcosPacket] = []
        while True:
            pkt = self._next()
            if pkt is None:
                break
            out.append(pkt)
        return out

    def _valid_at(self, k: int) -> bool:
        buf = self._buf
        if len(buf) < k + 3:
            return False
        n = buf[k + 2]
        end = k + n + 3
        if not MIN_COUNT <= n <= MAX_COUNT or end > len(buf):
            return False
        return checksum(memoryview(buf)[k + 3:end - 2]) == int.from_bytes(buf[end - 2:end], "big")

    def _drop(self, count: int) -> None:
        self.garbage_bytes += count
        del self._buf[:count]

    def _next(self) -> ArcosPacket | None:
        buf = self._buf
        while True:
            i = buf.find(SYNC_HEADER)
            if i < 0:
                keep = 1 if buf and buf[-1] == 0xFA else 0
                self._drop(len(buf) - keep)
                return None
            if i:
                self._drop(i)
            if len(buf) < 3:
                return None
            n = buf[2]
            if not MIN_COUNT <= n <= MAX_COUNT:
                self.bad_lengths += 1
                self._drop(2)
                continue
            total = n + 3
            if len(buf) < total:
                k = buf.find(SYNC_HEADER, 2)
                while k >= 0 and not self._valid_at(k):
                    k = buf.find(SYNC_HEADER, k + 1)
                if k < 0:
                    return None
                self._drop(k)
                continue
            payload = bytes(buf[3:total - 2])
            if checksum(payload) != int.from_bytes(buf[total - 2:total], "big"):
                self.bad_checksums += 1
                self._drop(2)
                continue
            del buf[:total]
            self.packets += 1
            return ArcosPacket(payload)


# --------------------------------------------------------------------------------------------
# robot data


@dataclass(frozen=True)
class RobotParams:
    """Conversion factors and limits of one robot model (defaults: p3dx-sh)."""

    subclass: str = "p3dx-sh"
    distance_mm_per_unit: float = 1.0
    angle_rad_per_unit: float = 2.0 * math.pi / 4096.0  # 0.001534 rad
    velocity_mm_s_per_unit: float = 1.0
    diff_conv: float = 0.0056  # omega = (R - L) / 2 * diff_conv  [rad/s per mm/s]
    range_mm_per_unit: float = 1.0
    max_velocity_mm_s: float = 2200.0
    max_rot_velocity_deg_s: float = 500.0
    vel2_divisor_mm_s: float = 20.0
    robot_radius_m: float = 0.25
    wheel_radius_m: float = 0.09
    battery_warn_v: float = 11.75
    battery_critical_v: float = 11.0


P3DX_SH = RobotParams()


@dataclass(frozen=True)
class RobotIdentity:
    """The three strings of the SYNC2 reply."""

    name: str
    robot_class: str
    subclass: str


def parse_sync2(packet: ArcosPacket | bytes) -> RobotIdentity:
    """Parse the SYNC2 reply: type 0x02 then name, class, subclass, each NUL-terminated."""
    payload = packet.payload if isinstance(packet, ArcosPacket) else bytes(packet)
    if not payload or payload[0] != SYNC2_REPLY_TYPE:
        raise ProtocolError("SYNC2 reply must have type 0x02", payload)
    parts = payload[1:].split(b"\x00")
    if len(parts) < 3:
        raise ProtocolError("SYNC2 reply needs three NUL-terminated strings", payload)
    name, cls, sub = (p.decode("latin-1") for p in parts[:3])
    return RobotIdentity(name, cls, sub.lower())


def encode_sync2_reply(name: str, robot_class: str = "Pioneer", subclass: str = "p3dx-sh") -> bytes:
    """The SYNC2 reply packet a robot sends (used by the emulator and tests)."""
    body = b"".join(s.encode("latin-1") + b"\x00" for s in (name, robot_class, subclass))
    return encode_packet(bytes([SYNC2_REPLY_TYPE]) + body)


def _signed15(v: int) -> int:
    return v - 0x8000 if v & 0x4000 else v


def _delta15(d: int) -> int:
    return ((d + 0x4000) & 0x7FFF) - 0x4000


class PoseUnwrapper:
    """Unwraps the 15-bit XPOS/YPOS counters into unbounded positions (in robot units).

    The first reading is taken as a signed 15-bit value; later readings add the wrapped delta
    (the robot cannot move 16 m between two SIPs).
    """

    def __init__(self) -> None:
        self._last: tuple[int, int] | None = None
        self.x = 0
        self.y = 0

    def reset(self) -> None:
        """Forget history (next reading starts again from its signed 15-bit value)."""
        self._last = None

    def update(self, raw_x: int, raw_y: int) -> tuple[int, int]:
        """Feed a raw (x, y) pair; return the unwrapped position."""
        raw_x &= 0x7FFF
        raw_y &= 0x7FFF
        if self._last is None:
            self.x, self.y = _signed15(raw_x), _signed15(raw_y)
        else:
            self.x += _delta15(raw_x - self._last[0])
            self.y += _delta15(raw_y - self._last[1])
        self._last = (raw_x, raw_y)
        return self.x, self.y


@dataclass(frozen=True)
class SIP:
    """A decoded standard server information packet. SI units, angles in (-pi, pi]."""

    x: float
    y: float
    theta: float
    left_velocity: float
    right_velocity: float
    battery_v: float
    stalled: bool
    left_stalled: bool
    right_stalled: bool
    motors_enabled: bool
    estop: bool
    estall: bool
    front_bumpers: int
    rear_bumpers: int
    control: float
    compass: int
    sonar: dict[int, float]
    grip: int
    anport: int
    analog: int
    digin: int
    digout: int
    packet_type: int
    raw_x: int
    raw_y: int
    raw_theta: int
    raw_flags: int
    raw_stall_bumpers: int
    raw_battery: int
    battery_x10: int | None = None
    charge_state: int | None = None
    rot_velocity: float | None = None
    fault_flags: int | None = None
    extra: bytes = b""
    diff_conv: float = P3DX_SH.diff_conv
    timestamp: float | None = None
    seq: int = 0
    battery_warn_v: float = field(default=P3DX_SH.battery_warn_v, repr=False)
    battery_critical_v: float = field(default=P3DX_SH.battery_critical_v, repr=False)

    @property
    def moving(self) -> bool:
        """Type 0x33 (the robot reports it is moving)."""
        return self.packet_type == 0x33

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, y, theta) odometry pose."""
        return (self.x, self.y, self.theta)

    @property
    def velocity(self) -> float:
        """Forward velocity (m/s) from the wheel speeds."""
        return 0.5 * (self.left_velocity + self.right_velocity)

    @property
    def omega(self) -> float:
        """Rotational velocity (rad/s): the ROTVEL field when present, else from the wheels."""
        if self.rot_velocity is not None:
            return self.rot_velocity
        return (self.right_velocity - self.left_velocity) * 1000.0 / 2.0 * self.diff_conv

    @property
    def bumpers(self) -> int:
        """Front bumper bits in bits 0-6, rear bumper bits in bits 7-13."""
        return self.front_bumpers | (self.rear_bumpers << 7)

    @property
    def battery_low(self) -> bool:
        """Below the warning level (11.75 V on a P3-DX)."""
        return self.battery_v < self.battery_warn_v

    @property
    def battery_critical(self) -> bool:
        """Below the critical level (11.0 V on a P3-DX)."""
        return self.battery_v < self.battery_critical_v


_SIP_HEAD = struct.Struct("<BHHhhhBHhHBB")  # type .. sonar count (20 bytes)
_SIP_TAIL = struct.Struct("<BBBBB")  # grip, anport, analog, digin, digout


def parse_sip(packet: ArcosPacket | bytes, params: RobotParams = P3DX_SH,
              unwrapper: PoseUnwrapper | None = None) -> SIP:
    """Decode a standard SIP (type 0x32/0x33) payload.

    Positions are unwrapped with ``unwrapper`` (or read as signed 15-bit values without one).
    Optional trailing fields are decoded only when bytes remain; anything beyond them is kept
    in ``extra``. Raises :class:`ProtocolError` for another type or a truncated packet.
    """
    p = packet.payload if isinstance(packet, ArcosPacket) else bytes(packet)
    if not p or p[0] not in SIP_TYPES:
        raise ProtocolError("not a standard SIP (type 0x32/0x33)", p, 0)
    if len(p) < _SIP_HEAD.size:
        raise ProtocolError(f"SIP truncated: {len(p)} < {_SIP_HEAD.size} bytes", p)
    (ptype, rx, ry, rth, lvel, rvel, batt, stall, control, flags, compass,
     nson) = _SIP_HEAD.unpack_from(p)
    off = _SIP_HEAD.size
    need = off + 3 * nson + _SIP_TAIL.size
    if len(p) < need:
        raise ProtocolError(f"SIP truncated: {nson} sonar readings need {need} bytes, "
                            f"got {len(p)}", p)
    sonar: dict[int, float] = {}
    for _ in range(nson):
        num, rng = struct.unpack_from("<BH", p, off)
        sonar[num] = rng * params.range_mm_per_unit / 1000.0
        off += 3
    grip, anport, analog, digin, digout = _SIP_TAIL.unpack_from(p, off)
    off += _SIP_TAIL.size
    opt: dict[str, Any] = {}
    if len(p) - off >= 2:
        opt["battery_x10"] = int.from_bytes(p[off:off + 2], "little")
        off += 2
        if len(p) - off >= 1:
            opt["charge_state"] = p[off]
            off += 1
            if len(p) - off >= 2:
                rv = int.from_bytes(p[off:off + 2], "little", signed=True)
                opt["rot_velocity"] = math.radians(rv / 10.0)
                off += 2
                if len(p) - off >= 2:
                    opt["fault_flags"] = int.from_bytes(p[off:off + 2], "little")
                    off += 2
    if unwrapper is not None:
        ux, uy = unwrapper.update(rx, ry)
    else:
        ux, uy = _signed15(rx & 0x7FFF), _signed15(ry & 0x7FFF)
    mm = params.distance_mm_per_unit / 1000.0
    vel = params.velocity_mm_s_per_unit / 1000.0
    bx10 = opt.get("battery_x10")
    battery_v = bx10 / 10.0 if bx10 else batt / 10.0
    return SIP(
        x=ux * mm,
        y=uy * mm,
        theta=float(wrap_angle(rth * params.angle_rad_per_unit)),
        left_velocity=lvel * vel,
        right_velocity=rvel * vel,
        battery_v=battery_v,
        stalled=bool(stall & 0x0101),
        left_stalled=bool(stall & 0x0001),
        right_stalled=bool(stall & 0x0100),
        motors_enabled=bool(flags & 0x0001),
        estop=bool(flags & 0x0020),
        estall=bool(flags & 0x0040),
        front_bumpers=(stall >> 1) & 0x7F,
        rear_bumpers=(stall >> 9) & 0x7F,
        control=float(wrap_angle(control * params.angle_rad_per_unit)),
        compass=compass,
        sonar=sonar,
        grip=grip,
        anport=anport,
        analog=analog,
        digin=digin,
        digout=digout,
        packet_type=ptype,
        raw_x=rx,
        raw_y=ry,
        raw_theta=rth,
        raw_flags=flags,
        raw_stall_bumpers=stall,
        raw_battery=batt,
        extra=p[off:],
        diff_conv=params.diff_conv,
        battery_warn_v=params.battery_warn_v,
        battery_critical_v=params.battery_critical_v,
        **opt,
    )


def encode_sip(*, x_mm: int, y_mm: int, theta_units: int, left_mm_s: int, right_mm_s: int,
               battery_dv: int = 125, stall_bumpers: int = 0, control: int = 0, flags: int = 1,
               compass: int = 0, sonar: dict[int, int] | None = None, digin: int = 0,
               moving: bool | None = None, trailing: bool = True, rot_vel_ddeg_s: int = 0,
               fault_flags: int = 0) -> bytes:
    """Build a standard SIP packet (robot units), e.g. for the emulator and tests."""
    sonar = sonar or {}
    if moving is None:
        moving = left_mm_s != 0 or right_mm_s != 0
    ptype = 0x33 if moving else 0x32

    def i16(v: int) -> int:
        return max(-32768, min(32767, int(v)))

    body = _SIP_HEAD.pack(ptype, int(x_mm) & 0x7FFF, int(y_mm) & 0x7FFF, i16(theta_units),
                          i16(left_mm_s), i16(right_mm_s), max(0, min(255, battery_dv)),
                          stall_bumpers & 0xFFFF, i16(control), flags & 0xFFFF, compass & 0xFF,
                          len(sonar))
    for num, rng in sonar.items():
        body += struct.pack("<BH", num & 0xFF, max(0, min(0xFFFF, int(rng))))
    body += _SIP_TAIL.pack(0, 0, 0, digin & 0xFF, 0)
    if trailing:
        body += struct.pack("<HBhH", max(0, min(0xFFFF, battery_dv)), 0, i16(rot_vel_ddeg_s),
                            fault_flags & 0xFFFF)
    return encode_packet(body)


# --------------------------------------------------------------------------------------------
# client


def _compose(origin: tuple[float, float, float], x: float, y: float,
             th: float) -> tuple[float, float, float]:
    ox, oy, oth = origin
    c, s = math.cos(oth), math.sin(oth)
    return ox + c * x - s * y, oy + s * x + c * y, float(wrap_angle(oth + th))


class ArcosClient:
    """Pioneer client over pyserial: a device path (``/dev/ttyUSB0``) or ``socket://host:port``.

    ``connect()`` runs SYNC0/1/2 (each after the echo of the previous one; SIPs during sync mean
    an open session, answered by CLOSE and a resync), then OPEN and ENABLE 1. A background
    thread keeps the link alive (see the module docstring). A ``0xFF`` reset packet triggers a
    resync at the next call; odometry then continues from the last pose (``origin``).

    Args:
        port_or_url: serial device or pyserial URL.
        baudrate: serial speed (ARCOS default 9600).
        timeout: seconds to wait for each handshake reply (and write timeout).
        keepalive_interval: PULSE when nothing was sent for this long (0 < s <= 0.5).
        sip_silence_timeout: connection lost after this long without a SIP.
        command_timeout: zero the velocity if ``set_velocity`` was not called for this long
            (``None`` disables; the robot's own 2 s watchdog cannot fire while the thread sends
            PULSEs).
        sync_attempts: failed handshake steps tolerated before :class:`HandshakeError`.
        enable_motors: send ENABLE 1 after OPEN.
        params: conversion factors (p3dx-sh).
    """

    def __init__(self, port_or_url: str, baudrate: int = 9600, timeout: float = 1.0, *,
                 keepalive_interval: float = 0.4, sip_silence_timeout: float = 8.0,
                 command_timeout: float | None = 2.0, sync_attempts: int = 5,
                 enable_motors: bool = True, params: RobotParams = P3DX_SH) -> None:
        if not 0.0 < keepalive_interval <= 0.5:
            raise ValueError(f"keepalive_interval must be in (0, 0.5] s, got {keepalive_interval}")
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        if not sip_silence_timeout > 0:
            raise ValueError(f"sip_silence_timeout must be > 0 s, got {sip_silence_timeout}")
        if command_timeout is not None and not command_timeout > 0:
            raise ValueError(f"command_timeout must be > 0 s or None, got {command_timeout}")
        self.url = port_or_url
        self.baudrate = int(baudrate)
        self.timeout = float(timeout)
        self.keepalive_interval = float(keepalive_interval)
        self.sip_silence_timeout = float(sip_silence_timeout)
        self.command_timeout = command_timeout
        self.sync_attempts = int(sync_attempts)
        self.enable_motors = enable_motors
        self.params = params
        self.identity: RobotIdentity | None = None
        self.buffer = ArcosBuffer()
        self.bad_sips = 0
        self.resets = 0
        self._port: Any = None
        self._thread: threading.Thread | None = None
        self._stop_evt = threading.Event()
        self._write_lock = threading.Lock()
        self._cond = threading.Condition()
        self._packets: collections.deque[ArcosPacket] = collections.deque(maxlen=64)
        self._syncing = False
        self._opened = False
        self._error: RealRobotError | None = None
        self._reset_pending = False
        self._closing = False
        self._latest: SIP | None = None
        self._seq = 0
        self._returned_seq = 0
        self._last_sip_time = 0.0
        self._last_tx = 0.0
        self._last_cmd_time = 0.0
        self._cmd_nonzero = False
        self._clamp_warned = False
        self._battery_level = "ok"
        self._unwrapper = PoseUnwrapper()
        self._origin = (0.0, 0.0, 0.0)

    # ---- context manager ---------------------------------------------------------------
    def __enter__(self) -> ArcosClient:
        if self._port is None:
            self.connect()
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.close()

    # ---- public API ----------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        """True between a successful ``connect()`` and ``close()`` while the link is healthy."""
        return self._port is not None and self._opened and self._error is None

    @property
    def latest_sip(self) -> SIP | None:
        """The newest SIP received (non-blocking; may be ``None``)."""
        return self._latest

    def connect(self) -> ArcosClient:
        """Open the port and run the handshake. Raises a
        :class:`~acslam_gym.envs.real.errors.DeviceUnreachable` subclass when the port cannot
        be opened (no such port, permission denied, busy, not a serial port, connection
        refused, timeout), :class:`HandshakeError` when the robot does not answer the
        handshake, or :class:`ConnectionLost`."""
        if self._port is not None:
            return self
        import serial  # optional dependency (extra "real")

        try:
            self._port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=0.05,
                                               write_timeout=self.timeout)
        except (serial.SerialException, OSError) as e:
            raise connect_error("robot (Pioneer 3-DX, ARCOS)", self.url, e) from e
        # socket:// links: disable Nagle so small command packets are not held back ~40 ms
        # (pyserial keeps the socket in a private attribute; best effort)
        sock = getattr(self._port, "_socket", None)
        if sock is not None:
            try:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError:
                pass
        self.buffer.clear()
        self._error = None
        self._reset_pending = False
        self._latest = None
        self._seq = self._returned_seq = 0
        self._origin = (0.0, 0.0, 0.0)
        self._stop_evt.clear()
        self._closing = False
        self._thread = threading.Thread(target=self._run, name=f"arcos-reader[{self.url}]",
                                        daemon=True)
        self._thread.start()
        try:
            self._handshake()
        except BaseException:
            self._shutdown()
            raise
        return self

    def set_velocity(self, v_m_s: float, omega_rad_s: float) -> tuple[float, float]:
        """Command forward (m/s) and rotational (rad/s) velocity via VEL and RVEL.

        Values are rounded to the protocol units (1 mm/s, 1 deg/s) and clamped to the robot's
        absolute caps (2200 mm/s, 500 deg/s). Returns the (v, omega) actually sent. Raises
        ``ValueError`` for NaN or infinite values.
        """
        v = float(v_m_s)
        w = float(omega_rad_s)
        if not math.isfinite(v):
            raise ValueError(f"linear velocity must be a finite number of m/s, got {v_m_s!r}")
        if not math.isfinite(w):
            raise ValueError(f"angular velocity must be a finite number of rad/s, got "
                             f"{omega_rad_s!r}")
        self._check()
        vmax = int(self.params.max_velocity_mm_s)
        wmax = int(self.params.max_rot_velocity_deg_s)
        mm = int(round(v * 1000.0))
        deg = int(round(math.degrees(w)))
        if abs(mm) > vmax or abs(deg) > wmax:
            lvl = logging.DEBUG if self._clamp_warned else logging.WARNING
            log.log(lvl, "velocity (%.3f m/s, %.3f rad/s) clamped to the caps (%d mm/s, %d deg/s)",
                    v, w, vmax, wmax)
            self._clamp_warned = True
            mm = max(-vmax, min(vmax, mm))
            deg = max(-wmax, min(wmax, deg))
        self._write(encode_command(Command.VEL, mm) + encode_command(Command.RVEL, deg))
        self._last_cmd_time = time.monotonic()
        self._cmd_nonzero = mm != 0 or deg != 0
        return mm / 1000.0, math.radians(deg)

    def read_sip(self, timeout: float | None = None) -> SIP:
        """Return the newest SIP not returned before, waiting for one if needed.

        ``timeout=None`` waits until the connection is declared lost (``sip_silence_timeout``
        without a SIP -> :class:`ConnectionLost`); with a timeout, :class:`ReadTimeout` is
        raised when nothing new arrives in time. Older unread SIPs are skipped.
        """
        deadline = None if timeout is None else time.monotonic() + float(timeout)
        while True:
            self._check()
            with self._cond:
                while True:
                    if self._error is not None:
                        raise self._error
                    if self._reset_pending:
                        break
                    if self._seq > self._returned_seq and self._latest is not None:
                        self._returned_seq = self._seq
                        return self._latest
                    wait = 0.1
                    if deadline is not None:
                        wait = deadline - time.monotonic()
                        if wait <= 0:
                            raise ReadTimeout(f"no SIP from {self.url} within {timeout} s")
                    self._cond.wait(min(wait, 0.1))

    def stop(self) -> None:
        """Stop the robot: STOP, VEL 0, RVEL 0 and ENABLE 0 (motors disabled)."""
        if self._port is None:
            return
        self._write(encode_command(Command.STOP) + encode_command(Command.VEL, 0)
                    + encode_command(Command.RVEL, 0) + encode_command(Command.ENABLE, 0))
        self._cmd_nonzero = False

    def enable_motors_now(self, on: bool = True) -> None:
        """Send ENABLE 1/0."""
        self._check()
        self._write(encode_command(Command.ENABLE, 1 if on else 0))

    def close(self) -> None:
        """Stop the robot, send CLOSE and close the port. Never raises (errors are logged).

        On ``socket://`` links the socket is half-closed first and drained until the peer
        closes (at most 0.5 s), so the stop commands cannot be lost to a TCP reset.
        """
        if self._port is None:
            return
        try:
            self.stop()
        except RealRobotError as e:
            log.warning("could not send stop to the robot at %s: %s", self.url, e)
        try:
            self._write(encode_command(Command.CLOSE))
        except RealRobotError as e:
            log.debug("CLOSE not sent: %s", e)
        self._shutdown()

    @property
    def stats(self) -> dict[str, int]:
        """Counters of the link (packets, bad checksums, garbage bytes, bad SIPs, resets)."""
        b = self.buffer
        return {"packets": b.packets, "bad_checksums": b.bad_checksums,
                "bad_lengths": b.bad_lengths, "garbage_bytes": b.garbage_bytes,
                "bad_sips": self.bad_sips, "resets": self.resets, "sips": self._seq}

    # ---- internals -----------------------------------------------------------------------
    def _shutdown(self) -> None:
        with self._cond:
            self._opened = False
            self._syncing = False
            self._closing = True
        thread = self._thread if self._thread is not threading.current_thread() else None
        sock = getattr(self._port, "_socket", None)
        if sock is not None and thread is not None and thread.is_alive():
            # TCP: half-close and let the reader drain until the peer closes (bounded). Closing
            # with unread data would send RST, and the peer may then drop our last commands.
            try:
                sock.shutdown(socket.SHUT_WR)
                thread.join(timeout=0.5)
            except OSError:
                pass
        self._stop_evt.set()
        if thread is not None:
            thread.join(timeout=2.0)
        self._thread = None
        port, self._port = self._port, None
        if port is not None:
            try:
                port.flush()
            except Exception:  # noqa: BLE001 - best effort on a dying port
                pass
            try:
                port.close()
            except Exception as e:  # noqa: BLE001
                log.debug("closing %s: %s", self.url, e)

    def _check(self) -> None:
        if self._port is None:
            raise ConnectionLost(f"ArcosClient({self.url!r}) is not connected; call connect()")
        if self._error is not None:
            raise self._error
        if self._reset_pending:
            self._resync()

    def _fail(self, err: RealRobotError) -> None:
        with self._cond:
            if self._error is None:
                log.error("%s", err)
                self._error = err
            self._opened = False
            self._cond.notify_all()

    def _write(self, data: bytes) -> None:
        port = self._port
        if port is None:
            raise ConnectionLost(f"ArcosClient({self.url!r}) is not connected")
        try:
            with self._write_lock:
                port.write(data)
                self._last_tx = time.monotonic()
        except Exception as e:  # serial.SerialException, OSError, timeouts
            err = ConnectionLost(f"write to {self.url} failed: {e}")
            self._fail(err)
            raise err from e

    def _run(self) -> None:
        port = self._port
        while not self._stop_evt.is_set():
            try:
                n = port.in_waiting
                data = port.read(n if n > 0 else 1)
            except Exception as e:  # noqa: BLE001 - any port failure ends the link
                if not (self._stop_evt.is_set() or self._closing):
                    self._fail(ConnectionLost(f"ARCOS link {self.url} failed: {e}"))
                return
            now = time.monotonic()
            if data:
                for pkt in self.buffer.feed(data):
                    self._handle(pkt, now)
            try:
                self._housekeeping(now)
            except RealRobotError:
                return

    def _handle(self, pkt: ArcosPacket, now: float) -> None:
        t = pkt.type
        if t in SIP_TYPES:
            with self._cond:
                self._last_sip_time = now
                if self._syncing or not self._opened:
                    self._packets.append(pkt)
                    self._cond.notify_all()
                    return
            try:
                sip = parse_sip(pkt, self.params, self._unwrapper)
            except ProtocolError as e:
                self.bad_sips += 1
                log.debug("bad SIP dropped: %s", e)
                return
            x, y, th = _compose(self._origin, sip.x, sip.y, sip.theta)
            with self._cond:
                self._seq += 1
                sip = replace(sip, x=x, y=y, theta=th, timestamp=now, seq=self._seq)
                self._latest = sip
                self._cond.notify_all()
            self._battery(sip)
        elif t == RESET_PACKET_TYPE:
            log.warning("robot at %s reports a microcontroller reset (0xFF)", self.url)
            with self._cond:
                self.resets += 1
                if self._opened:
                    self._reset_pending = True
                    self._opened = False
                self._cond.notify_all()
        else:
            with self._cond:
                self._packets.append(pkt)
                self._cond.notify_all()

    def _battery(self, sip: SIP) -> None:
        level = "critical" if sip.battery_critical else "low" if sip.battery_low else "ok"
        if level != self._battery_level:
            if level == "critical":
                log.error("battery critically low: %.1f V", sip.battery_v)
            elif level == "low":
                log.warning("battery low: %.1f V", sip.battery_v)
            else:
                log.info("battery ok: %.1f V", sip.battery_v)
            self._battery_level = level

    def _housekeeping(self, now: float) -> None:
        if not self._opened or self._error is not None:
            return
        if self._cmd_nonzero and self.command_timeout is not None and (
                now - self._last_cmd_time > self.command_timeout):
            log.warning("no velocity command for %.1f s: stopping the robot", self.command_timeout)
            self._cmd_nonzero = False
            self._write(encode_command(Command.VEL, 0) + encode_command(Command.RVEL, 0))
        if now - self._last_tx >= self.keepalive_interval:
            self._write(encode_command(Command.PULSE))
        silent = now - self._last_sip_time
        if silent > self.sip_silence_timeout:
            self._fail(ConnectionLost(f"no SIP from the robot at {self.url} for {silent:.1f} s "
                                      f"(limit {self.sip_silence_timeout} s)"))

    def _wait_reply(self, step: int, timeout: float) -> ArcosPacket | None:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                while self._packets:
                    pkt = self._packets.popleft()
                    if pkt.type == step or pkt.type in SIP_TYPES:
                        return pkt
                    log.debug("handshake: skipping packet type %s", pkt.type)
                if self._error is not None:
                    raise self._error
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)

    def _drain_session(self, quiet: float = 0.3, limit: float = 2.0) -> None:
        end = time.monotonic() + limit
        while time.monotonic() < end:
            last = self._last_sip_time
            time.sleep(quiet)
            if self._last_sip_time == last:
                break
        with self._cond:
            self._packets.clear()

    def _handshake(self) -> None:
        with self._cond:
            self._syncing = True
            self._opened = False
            self._packets.clear()
        step = failures = 0
        while step < 3:
            if failures >= self.sync_attempts:
                raise HandshakeError(f"robot (Pioneer 3-DX, ARCOS) at {self.url} did not answer "
                                     f"the handshake (timeout: stuck at SYNC{step} after "
                                     f"{failures} attempts of {self.timeout} s)")
            self._write(encode_command(step))
            pkt = self._wait_reply(step, self.timeout)
            if pkt is None:
                log.debug("no echo of SYNC%d, restarting at SYNC0", step)
                failures += 1
                step = 0
                continue
            if pkt.type in SIP_TYPES:
                log.warning("robot at %s sends SIPs during sync (open session): CLOSE and resync",
                            self.url)
                self._write(encode_command(Command.CLOSE))
                self._drain_session()
                failures += 1
                step = 0
                continue
            if step == 2:
                try:
                    self.identity = parse_sync2(pkt)
                except ProtocolError as e:
                    log.debug("bad SYNC2 reply: %s", e)
                    failures += 1
                    step = 0
                    continue
                if self.identity.subclass != self.params.subclass:
                    log.warning("robot subclass %r; using the %s conversion factors",
                                self.identity.subclass, self.params.subclass)
            step += 1
        log.info("synced with %s", self.identity)
        self._unwrapper.reset()
        opening = encode_command(Command.OPEN)
        if self.enable_motors:
            opening += encode_command(Command.ENABLE, 1)
        self._write(opening)
        now = time.monotonic()
        with self._cond:
            self._packets.clear()
            self._syncing = False
            self._opened = True
            self._last_sip_time = now
            self._cmd_nonzero = False
            start = self._seq
            deadline = now + max(self.timeout, 1.0)
            while self._seq == start:
                if self._error is not None:
                    raise self._error
                left = deadline - time.monotonic()
                if left <= 0:
                    self._opened = False
                    raise HandshakeError(f"robot at {self.url} sent no SIP after OPEN")
                self._cond.wait(left)

    def _resync(self) -> None:
        with self._cond:
            self._reset_pending = False
            if self._latest is not None:
                self._origin = self._latest.pose
        log.warning("resynchronising with %s after a reset; odometry continues from %s",
                    self.url, self._origin)
        self._handshake()
