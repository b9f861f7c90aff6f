"""SICK LMS100 (LMS1xx) over SOPAS: ``LMDscandata`` decoding/encoding and a TCP client.

Framing, value coding and streaming buffers for CoLa-A and CoLa-B live in
:mod:`acslam_gym.envs.real.sopas` and are re-exported here.

Conventions of :class:`Scan`:

* ``ranges`` in metres; raw distance values ``<= INVALID_RAW_MAX`` (15) are the device's
  no-echo / error codes (0, 3, ...) and become NaN. The LMS100's minimum range is about
  0.5 m, so no real echo is that close. Distances = raw * scale + offset (mm).
* ``angles`` in radians in the robot frame: robot angle = SICK angle - 90 deg (SICK 90 deg is
  straight ahead), wrapped to (-pi, pi]; 541 beams at 0.5 deg span -135..+135 deg.
* The number of points comes from the telegram itself, never from ``LMPoutputRange``.

Optional trailing blocks (position, name, comment, time, event) are decoded in the documented
order. Some devices (the LMS511 test fixture, for one) omit the comment flag; that layout is
tried next. If neither layout consumes the telegram exactly, the scan is still returned with
``optional_blocks_ok=False`` (the measurement part is validated strictly).
"""

from __future__ import annotations

import collections
import functools
import logging
import math
import socket
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from acslam_gym.angles import wrap_angle

from .errors import (
    ConnectionLost,
    DeviceError,
    DeviceNotReady,
    NoAnswer,
    ProtocolError,
    RealRobotError,
    ScanTimeout,
    connect_error,
)
from .sopas import (
    ANSWER_TYPE,
    COLA_A,
    COLA_B,
    ColaABuffer,
    ColaAReader,
    ColaBBuffer,
    ColaBReader,
    Param,
    Telegram,
    encode_payload,
    encode_telegram,
    frame_cola_a,
    frame_cola_b,
    make_buffer,
    normalize_dialect,
    parse_telegram,
    xor_checksum,
)

__all__ = [
    "COLA_A",
    "COLA_B",
    "DEFAULT_PASSWORD",
    "INVALID_RAW_MAX",
    "STATUS_NAMES",
    "Channel",
    "ColaABuffer",
    "ColaBBuffer",
    "DeviceTime",
    "LMS100Client",
    "OutputRange",
    "Param",
    "Position",
    "Scan",
    "ScanConfig",
    "ScanEvent",
    "decode_scandata",
    "encode_payload",
    "encode_scandata",
    "encode_telegram",
    "frame_cola_a",
    "frame_cola_b",
    "make_buffer",
    "parse_telegram",
    "xor_checksum",
]

log = logging.getLogger(__name__)

#: raw distance values up to this are no-echo/error codes, not distances (-> NaN)
INVALID_RAW_MAX = 15
#: robot-frame angle = SICK angle + this
SICK_TO_ROBOT_DEG = -90.0
#: password of the "authorised client" access level 3
DEFAULT_PASSWORD = 0xF4724744
#: STlms first field
STATUS_NAMES = {0: "undefined", 1: "init", 2: "config", 3: "idle", 4: "rotating",
                5: "preparing", 6: "ready", 7: "measuring"}
_MAX_CHANNELS = 8
_MAX_ENCODERS = 8


# --------------------------------------------------------------------------------------------
# data types


@dataclass(frozen=True, eq=False)
class Channel:
    """One output channel as sent: name (DIST1/DIST2/RSSI1/RSSI2), scale, offset, start angle
    and step in 1/10000 deg (SICK frame), raw values, and the value width (16 or 8 bits)."""

    name: str
    scale: float
    offset: float
    start_angle: int
    step: int
    values: np.ndarray
    bits: int = 16

    @property
    def count(self) -> int:
        """Number of values."""
        return int(self.values.shape[0])

    def scaled(self) -> np.ndarray:
        """values * scale + offset (mm for distances)."""
        return self.values.astype(np.float64) * self.scale + self.offset

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Channel):
            return NotImplemented
        return (self.name, self.scale, self.offset, self.start_angle, self.step, self.bits) == (
            other.name, other.scale, other.offset, other.start_angle, other.step, other.bits
        ) and np.array_equal(self.values, other.values)

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class DeviceTime:
    """The telegram's time block."""

    year: int
    month: int
    day: int
    hour: int
    minute: int
    second: int
    microsecond: int


@dataclass(frozen=True)
class Position:
    """The telegram's position block (as sent)."""

    x: float
    y: float
    z: float
    rot_x: float
    rot_y: float
    rot_z: float
    rot_type: int


@dataclass(frozen=True)
class ScanEvent:
    """The telegram's event block (``FDIN``...)."""

    kind: str
    encoder: int
    time_us: int
    angle: int  # 1/10000 deg


@dataclass(frozen=True, eq=False)
class Scan:
    """A decoded ``LMDscandata`` telegram (SI units, robot-frame angles)."""

    ranges: np.ndarray
    angles: np.ndarray
    scan_counter: int
    telegram_counter: int
    timestamp_us: int
    transmission_us: int
    frequency_hz: float
    measurement_frequency_hz: float
    rssi: np.ndarray | None = None
    ranges2: np.ndarray | None = None
    rssi2: np.ndarray | None = None
    device_status: tuple[int, int] = (0, 0)
    version: int = 1
    device_number: int = 0
    serial_number: int = 0
    inputs: tuple[int, int] = (0, 0)
    outputs: tuple[int, int] = (0, 0)
    reserved: int = 0
    encoders: tuple[tuple[int, int], ...] = ()
    channels: tuple[Channel, ...] = ()
    position: Position | None = None
    device_name: str | None = None
    comment: str | None = None
    device_time: DeviceTime | None = None
    event: ScanEvent | None = None
    optional_blocks_ok: bool = True
    command: str = "sSN"
    received_at: float | None = field(default=None, compare=False)

    @property
    def num_points(self) -> int:
        """Number of beams."""
        return int(self.ranges.shape[0])

    @property
    def angle_min(self) -> float:
        """First beam angle (rad, robot frame)."""
        return float(self.angles[0]) if self.num_points else math.nan

    @property
    def angle_increment(self) -> float:
        """Angular step between beams (rad)."""
        d1 = self.channel("DIST1")
        return math.radians(d1.step / 10000.0) if d1 is not None else math.nan

    def channel(self, name: str) -> Channel | None:
        """The channel called ``name`` (e.g. ``"RSSI1"``), if sent."""
        for c in self.channels:
            if c.name == name:
                return c
        return None


@dataclass(frozen=True)
class ScanConfig:
    """``LMPscancfg``: frequency (Hz), sectors, resolution and field of view (SICK deg)."""

    frequency_hz: float
    sectors: int
    resolution_deg: float
    start_angle_deg: float
    stop_angle_deg: float


@dataclass(frozen=True)
class OutputRange:
    """``LMPoutputRange``: resolution and output field of view (SICK deg)."""

    count: int
    resolution_deg: float
    start_angle_deg: float
    stop_angle_deg: float


# --------------------------------------------------------------------------------------------
# decoding


@functools.lru_cache(maxsize=32)
def _angles(start: int, step: int, count: int) -> np.ndarray:
    deg = (start + step * np.arange(count, dtype=np.float64)) / 10000.0 + SICK_TO_ROBOT_DEG
    out = np.asarray(wrap_angle(np.deg2rad(deg)), dtype=np.float64).reshape(count)
    out.flags.writeable = False
    return out


def _read_channel(r: ColaAReader | ColaBReader, bits: int) -> Channel:
    name = r.fixed(5).decode("latin-1")
    scale = r.f32()
    offset = r.f32()
    start = r.i32()
    step = r.u16()
    count = r.u16()
    if not (math.isfinite(scale) and math.isfinite(offset)):
        raise ProtocolError(f"channel {name!r}: non-finite scale/offset {scale}/{offset}",
                            r.context)
    return Channel(name, scale, offset, start, step, r.values(count, bits), bits)


def _flag(r: ColaAReader | ColaBReader, what: str) -> bool:
    v = r.u16()
    if v > 1:
        raise ProtocolError(f"{what} flag must be 0 or 1, got {v}", r.context)
    return v == 1


def _read_trailer(r: ColaAReader | ColaBReader, with_comment: bool) -> dict[str, object]:
    out: dict[str, object] = {}
    if _flag(r, "position"):
        out["position"] = Position(r.f32(), r.f32(), r.f32(), r.f32(), r.f32(), r.f32(), r.u8())
    if _flag(r, "name"):
        out["device_name"] = r.string()
    if with_comment and _flag(r, "comment"):
        out["comment"] = r.string()
    if _flag(r, "time"):
        out["device_time"] = DeviceTime(r.u16(), r.u8(), r.u8(), r.u8(), r.u8(), r.u8(), r.u32())
    if _flag(r, "event"):
        out["event"] = ScanEvent(r.fixed(4).decode("latin-1"), r.u32(), r.u32(), r.i32())
    if not r.at_end:
        raise ProtocolError(f"{r.remaining} unexpected bytes after the optional blocks",
                            r.context)
    return out


def decode_scandata(payload: bytes, dialect: str) -> Scan:
    """Decode one ``sSN``/``sRA LMDscandata`` telegram payload.

    ``payload`` is what lies between the framing: for CoLa-A the ASCII between STX and ETX,
    for CoLa-B the payload without marker, length and checksum. Raises
    :class:`~acslam_gym.envs.real.errors.ProtocolError` (showing the bytes) for anything malformed.
    """
    tel = parse_telegram(payload, dialect)
    if tel.name != "LMDscandata" or tel.cmd_type not in ("sSN", "sRA"):
        raise ProtocolError(f"not an LMDscandata telegram: {tel.cmd_type} {tel.name}",
                            tel.payload[:40])
    r = tel.reader()
    version = r.u16()
    device_number = r.u16()
    serial_number = r.u32()
    status = (r.u8(), r.u8())
    telegram_counter = r.u16()
    scan_counter = r.u16()
    t_start = r.u32()
    t_tx = r.u32()
    inputs = (r.u8(), r.u8())
    outputs = (r.u8(), r.u8())
    reserved = r.u16()
    freq = r.u32()
    mfreq = r.u32()
    n_enc = r.u16()
    if n_enc > _MAX_ENCODERS:
        raise ProtocolError(f"implausible encoder count {n_enc}", tel.payload)
    encoders = tuple((r.u32(), r.u16()) for _ in range(n_enc))
    chans: list[Channel] = []
    for bits in (16, 8):
        n = r.u16()
        if n > _MAX_CHANNELS:
            raise ProtocolError(f"implausible {bits}-bit channel count {n}", tel.payload)
        chans.extend(_read_channel(r, bits) for _ in range(n))
    trailer: dict[str, object] = {}
    blocks_ok = True
    if not r.at_end:
        for with_comment in (True, False):
            rr = r.clone()
            try:
                trailer = _read_trailer(rr, with_comment)
                break
            except ProtocolError as e:
                err = e
        else:
            blocks_ok = False
            log.debug("optional blocks of LMDscandata not understood: %s", err)
    by_name = {c.name: c for c in chans}
    d1 = by_name.get("DIST1")
    if d1 is None:
        raise ProtocolError(f"LMDscandata without a DIST1 channel (channels: {list(by_name)})",
                            tel.payload[:80])
    ranges = _ranges(d1)
    angles = _angles(d1.start_angle, d1.step, d1.count).copy()

    def aligned(name: str, dist: bool) -> np.ndarray | None:
        c = by_name.get(name)
        if c is None or c.count != d1.count:
            return None
        return _ranges(c) if dist else c.scaled()

    return Scan(
        ranges=ranges, angles=angles, scan_counter=scan_counter,
        telegram_counter=telegram_counter, timestamp_us=t_start, transmission_us=t_tx,
        frequency_hz=freq / 100.0, measurement_frequency_hz=mfreq * 100.0,
        rssi=aligned("RSSI1", False), ranges2=aligned("DIST2", True),
        rssi2=aligned("RSSI2", False), device_status=status, version=version,
        device_number=device_number, serial_number=serial_number, inputs=inputs,
        outputs=outputs, reserved=reserved, encoders=encoders, channels=tuple(chans),
        optional_blocks_ok=blocks_ok, command=tel.cmd_type,
        **trailer,  # type: ignore[arg-type]
    )


def _ranges(c: Channel) -> np.ndarray:
    mm = c.values.astype(np.float64)
    if c.scale != 1.0 or c.offset != 0.0:
        mm = mm * c.scale + c.offset
    out = mm / 1000.0
    out[c.values <= INVALID_RAW_MAX] = np.nan
    return out


def _channel_params(c: Channel) -> list[Param]:
    return [Param("f32", c.scale), Param("f32", c.offset), Param("i32", int(c.start_angle)),
            Param("u16", int(c.step)), Param("u16", c.count)]


def encode_scandata(dialect: str, channels16: Sequence[Channel],
                    channels8: Sequence[Channel] = (), *, command: str = "sSN",
                    version: int = 1, device_number: int = 1, serial_number: int = 0x00A037B9,
                    device_status: tuple[int, int] = (0, 0), telegram_counter: int = 0,
                    scan_counter: int = 0, timestamp_us: int = 0, transmission_us: int = 0,
                    inputs: tuple[int, int] = (0, 0), outputs: tuple[int, int] = (0, 0),
                    reserved: int = 0, frequency_hz: float = 50.0,
                    measurement_frequency_hz: float = 36000.0,
                    encoders: Sequence[tuple[int, int]] = (), position: Position | None = None,
                    device_name: str | None = None, comment: str | None = None,
                    device_time: DeviceTime | None = None, event: ScanEvent | None = None,
                    trailer: bool = True, comment_flag: bool = True) -> bytes:
    """Build an ``LMDscandata`` telegram payload (no framing) in ``dialect``.

    The inverse of :func:`decode_scandata` (used by the emulator and the tests).
    ``trailer=False`` omits the optional-block flags altogether; ``comment_flag=False`` omits
    the comment flag (as the LMS511 fixture does).
    """
    d = normalize_dialect(dialect)
    pieces: list[Param | bytes] = [
        Param("u16", version), Param("u16", device_number), Param("u32", serial_number),
        Param("u8", device_status[0]), Param("u8", device_status[1]),
        Param("u16", telegram_counter & 0xFFFF), Param("u16", scan_counter & 0xFFFF),
        Param("u32", timestamp_us & 0xFFFFFFFF), Param("u32", transmission_us & 0xFFFFFFFF),
        Param("u8", inputs[0]), Param("u8", inputs[1]), Param("u8", outputs[0]),
        Param("u8", outputs[1]), Param("u16", reserved),
        Param("u32", int(round(frequency_hz * 100))),
        Param("u32", int(round(measurement_frequency_hz / 100))),
        Param("u16", len(encoders)),
    ]
    for pos, speed in encoders:
        pieces += [Param("u32", pos), Param("u16", speed)]
    for chans, bits in ((channels16, 16), (channels8, 8)):
        pieces.append(Param("u16", len(chans)))
        for c in chans:
            if c.bits != bits:
                raise ValueError(f"channel {c.name} has {c.bits} bits, listed as {bits}-bit")
            name = c.name.encode("latin-1")
            if len(name) != 5:
                raise ValueError(f"channel name must be 5 characters, got {c.name!r}")
            pieces.append(name)
            pieces += _channel_params(c)
            vals = np.asarray(c.values, dtype=np.int64)
            if vals.size and (vals.min() < 0 or vals.max() >= 1 << bits):
                raise ValueError(f"channel {c.name} values must fit {bits} bits")
            if vals.size:
                if d == COLA_A:
                    pieces.append(b" ".join(b"%X" % v for v in vals.tolist()))
                else:
                    pieces.append(vals.astype(">u2" if bits == 16 else "u1").tobytes())
    if trailer:
        pieces.append(Param("u16", int(position is not None)))
        if position is not None:
            pieces += [Param("f32", v) for v in (position.x, position.y, position.z,
                                                 position.rot_x, position.rot_y, position.rot_z)]
            pieces.append(Param("u8", position.rot_type))
        pieces.append(Param("u16", int(device_name is not None)))
        if device_name is not None:
            pieces.append(Param("str", device_name))
        if comment_flag:
            pieces.append(Param("u16", int(comment is not None)))
            if comment is not None:
                pieces.append(Param("str", comment))
        pieces.append(Param("u16", int(device_time is not None)))
        if device_time is not None:
            t = device_time
            pieces += [Param("u16", t.year), Param("u8", t.month), Param("u8", t.day),
                       Param("u8", t.hour), Param("u8", t.minute), Param("u8", t.second),
                       Param("u32", t.microsecond)]
        pieces.append(Param("u16", int(event is not None)))
        if event is not None:
            kind = event.kind.encode("latin-1")
            if len(kind) != 4:
                raise ValueError(f"event kind must be 4 characters, got {event.kind!r}")
            pieces += [kind, Param("u32", event.encoder), Param("u32", event.time_us),
                       Param("i32", event.angle)]
    head = f"{command} LMDscandata ".encode("ascii")
    if d == COLA_A:
        return head + b" ".join(x.cola_a() if isinstance(x, Param) else x for x in pieces)
    return head + b"".join(x.cola_b() if isinstance(x, Param) else x for x in pieces)


# --------------------------------------------------------------------------------------------
# client


class LMS100Client:
    """SICK LMS100 client over TCP (CoLa-A on port 2111, or CoLa-B).

    A background thread reads the socket, splits frames, decodes every ``sSN LMDscandata``
    (keeping the newest) and queues other telegrams; requests are matched to answers by
    command type and name (duplicates, other answers and unsolicited events such as
    ``sSN LIDoutputstate`` are skipped); ``sFA`` raises :class:`DeviceError`.

    Stale stream: :meth:`read_scan` waits ``scan_timeout`` (default ``stale_periods`` scan
    periods, at least ``min_scan_timeout`` s); if no scan comes, it logs a warning and, with
    ``auto_reconnect``, reconnects and re-runs :meth:`start` up to ``max_reconnects`` times,
    sleeping ``backoff_initial * 2**k`` s (capped at ``backoff_max``) before attempt ``k``.
    If that fails it raises :class:`ScanTimeout`. ``on_stall(reason)``, if given, is called
    once per detected stall before the reconnect attempts (the gym env uses it to halt the
    robot while the laser recovers); an exception it raises is logged, not propagated.

    As a context manager it connects and starts on entry and stops/closes on exit.
    """

    def __init__(self, host: str, port: int = 2111, dialect: str = "cola-a",
                 timeout: float = 2.0, *, stale_periods: float = 5.0,
                 min_scan_timeout: float = 0.2, scan_timeout: float | None = None,
                 ready_timeout: float = 30.0, poll_interval: float = 0.25,
                 auto_reconnect: bool = True, max_reconnects: int = 5,
                 backoff_initial: float = 0.5, backoff_max: float = 8.0,
                 remission: bool = False, time_block: bool = False, name_block: bool = False,
                 access_level: int = 3, password: int = DEFAULT_PASSWORD,
                 stop_measurement_on_close: bool = True,
                 on_stall: Callable[[str], None] | None = None) -> None:
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        if scan_timeout is not None and not scan_timeout > 0:
            raise ValueError(f"scan_timeout must be > 0 s or None, got {scan_timeout}")
        if max_reconnects < 0:
            raise ValueError(f"max_reconnects must be >= 0, got {max_reconnects}")
        self.host = host
        self.port = int(port)
        self.dialect = normalize_dialect(dialect)
        self.timeout = float(timeout)
        self.stale_periods = float(stale_periods)
        self.min_scan_timeout = float(min_scan_timeout)
        self._scan_timeout = scan_timeout
        self.ready_timeout = float(ready_timeout)
        self.poll_interval = float(poll_interval)
        self.auto_reconnect = auto_reconnect
        self.max_reconnects = int(max_reconnects)
        self.backoff_initial = float(backoff_initial)
        self.backoff_max = float(backoff_max)
        self.remission = remission
        self.time_block = time_block
        self.name_block = name_block
        self.access_level = int(access_level)
        self.password = int(password)
        self.stop_measurement_on_close = stop_measurement_on_close
        self.on_stall = on_stall
        self.scan_config: ScanConfig | None = None
        self.output_range: OutputRange | None = None
        self.states_seen: list[tuple[int, str]] = []
        self.reconnects = 0
        self.bad_scans = 0
        self.bad_frames = 0
        self.scans_skipped = 0
        self.skipped_answers = 0
        self._sock: socket.socket | None = None
        self._buffer: ColaABuffer | ColaBBuffer = make_buffer(self.dialect)
        self._thread: threading.Thread | None = None
        self._stop_evt = threading.Event()
        self._cond = threading.Condition()
        self._req_lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._answers: collections.deque[Telegram] = collections.deque(maxlen=128)
        self._error: RealRobotError | None = None
        self._latest: Scan | None = None
        self._seq = 0
        self._returned_seq = 0
        self._last_scan_time = 0.0
        self._started = False

    # ---- context manager ---------------------------------------------------------------
    def __enter__(self) -> LMS100Client:
        self.connect()
        if not self._started:
            try:
                self.start()
            except BaseException:
                self.close()
                raise
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self.close()

    # ---- public API ----------------------------------------------------------------------
    @property
    def scan_timeout(self) -> float:
        """Seconds without a scan before the stream counts as stalled."""
        if self._scan_timeout is not None:
            return self._scan_timeout
        freq = self.scan_config.frequency_hz if self.scan_config else 0.0
        if self._latest is not None and self._latest.frequency_hz > 0:
            freq = self._latest.frequency_hz
        if not freq > 0:
            freq = 25.0
        return max(self.stale_periods / freq, self.min_scan_timeout)

    @property
    def connected(self) -> bool:
        """True while the TCP link is up."""
        return self._sock is not None and self._error is None

    def connect(self) -> LMS100Client:
        """Open the TCP connection and start the reader thread."""
        if self._sock is not None and self._error is None:
            return self
        self._disconnect()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.timeout)
        except OSError as e:
            raise connect_error("laser (SICK LMS100, SOPAS)", f"{self.host}:{self.port}",
                                e) from e
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(0.1)
        self._sock = sock
        self._buffer = make_buffer(self.dialect)
        self._error = None
        self._started = False
        with self._cond:
            self._answers.clear()
        self._stop_evt = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(sock, self._stop_evt),
                                        name=f"lms100-reader[{self.host}:{self.port}]",
                                        daemon=True)
        self._thread.start()
        return self

    def start(self) -> None:
        """Run the documented start-up: log in (level 3), read LMPscancfg and LMPoutputRange,
        write LMDscandatacfg, LMCstartmeas, poll STlms until 7, Run, ``sEN LMDscandata 1``.

        Raises :class:`DeviceError` (refusals, ``sFA``), :class:`DeviceNotReady` (state 7 not
        reached within ``ready_timeout``) or :class:`ConnectionLost`.
        """
        self.connect()
        self._login()
        r = self._request("sRN", "LMPscancfg").reader()
        self.scan_config = ScanConfig(r.u32() / 100.0, r.u16(), r.u32() / 10000.0,
                                      r.i32() / 10000.0, r.i32() / 10000.0)
        r = self._request("sRN", "LMPoutputRange").reader()
        self.output_range = OutputRange(r.u16(), r.u32() / 10000.0, r.i32() / 10000.0,
                                        r.i32() / 10000.0)
        log.info("LMS100 %s:%d %s, output %s", self.host, self.port, self.scan_config,
                 self.output_range)
        self._request("sWN", "LMDscandatacfg", self._datacfg_params())
        code = self._request("sMN", "LMCstartmeas").reader().u8()
        if code != 0:
            raise DeviceError(f"LMS100 refused LMCstartmeas (answer {code})",
                              request="sMN LMCstartmeas")
        self._wait_measuring()
        ok = self._request("sMN", "Run").reader().u8()
        if ok != 1:
            raise DeviceError(f"LMS100 refused Run (answer {ok})", request="sMN Run")
        self._request("sEN", "LMDscandata", [Param("u8", 1)])
        with self._cond:
            self._last_scan_time = time.monotonic()
            self._started = True

    def read_scan(self, timeout: float | None = None, *, recover: bool | None = None) -> Scan:
        """Return the newest scan not returned before, waiting up to ``timeout`` (default
        :attr:`scan_timeout`). Older unread scans are skipped (counted in ``scans_skipped``).

        A stalled stream or a dropped link is reported (log warning, ``on_stall``) and, with
        ``auto_reconnect``, recovered by reconnecting with back-off; otherwise or if that fails
        :class:`ScanTimeout` is raised. ``recover=False`` is a plain bounded wait: no scan in
        time raises :class:`ScanTimeout` at once (logged at debug level, no ``on_stall``, no
        reconnect; call again to recover); ``None`` follows ``auto_reconnect``.
        """
        if self._sock is None and not self.auto_reconnect:
            raise ConnectionLost("LMS100Client is not connected; call connect() and start()")
        wait = self.scan_timeout if timeout is None else float(timeout)
        scan = self._wait_scan(wait)
        if scan is not None:
            return scan
        why = str(self._error) if self._error is not None else (
            f"no LMDscandata for {wait:.2f} s")
        if recover is False:
            log.debug("LMS100 %s:%d: %s", self.host, self.port, why)
            raise ScanTimeout(f"LMS100 at {self.host}:{self.port}: {why}")
        log.warning("LMS100 %s:%d: %s", self.host, self.port, why)
        if self.on_stall is not None:
            try:
                self.on_stall(why)
            except Exception as e:  # noqa: BLE001 - a failing hook must not hide the stall
                log.error("LMS100 on_stall hook failed: %s", e)
        if not self.auto_reconnect:
            raise ScanTimeout(f"LMS100 at {self.host}:{self.port}: {why}")
        return self._recover(why)

    def poll_scan(self) -> Scan:
        """Request one scan (``sRN LMDscandata``) and decode the ``sRA`` answer."""
        tel = self._request("sRN", "LMDscandata")
        return decode_scandata(tel.payload, self.dialect)

    def stop(self) -> None:
        """Stop streaming (``sEN LMDscandata 0``) and measuring (log in, LMCstopmeas)."""
        if self._sock is None or self._error is not None:
            return
        self._request("sEN", "LMDscandata", [Param("u8", 0)])
        with self._cond:
            self._started = False
        if self.stop_measurement_on_close:
            self._login()
            self._request("sMN", "LMCstopmeas")

    def close(self) -> None:
        """Stop (best effort) and disconnect. Never raises."""
        if self._sock is not None and self._started:
            try:
                self.stop()
            except RealRobotError as e:
                log.warning("LMS100 stop failed: %s", e)
        self._disconnect()

    @property
    def stats(self) -> dict[str, int]:
        """Counters: frames, garbage, bad checksums, bad scans, skipped scans, reconnects."""
        b = self._buffer
        return {"frames": b.frames, "garbage_bytes": b.garbage_bytes,
                "bad_checksums": getattr(b, "bad_checksums", 0),
                "dropped_frames": b.dropped_frames, "bad_scans": self.bad_scans,
                "bad_frames": self.bad_frames, "scans": self._seq,
                "scans_skipped": self.scans_skipped, "reconnects": self.reconnects,
                "skipped_answers": self.skipped_answers}

    # ---- internals -----------------------------------------------------------------------
    def _datacfg_params(self) -> list[Param]:
        return [Param("u8", 1, digits=2), Param("u8", 0, digits=2),  # channel 1
                Param("u8", int(self.remission)), Param("u8", 1),  # remission, 16-bit
                Param("u8", 0), Param("u8", 0, digits=2), Param("u8", 0, digits=2),  # unit, enc
                Param("u8", 0), Param("u8", int(self.name_block)), Param("u8", 0),
                Param("u8", int(self.time_block)), Param("i16", 1, dec=True)]

    def _login(self) -> None:
        tel = self._request("sMN", "SetAccessMode", [Param("u8", self.access_level, digits=2),
                                                     Param("u32", self.password)])
        ok = tel.reader().u8()
        if ok != 1:
            raise DeviceError(f"LMS100 refused login at access level {self.access_level} "
                              f"(sAN SetAccessMode {ok})", request="sMN SetAccessMode")

    def _wait_measuring(self) -> None:
        deadline = time.monotonic() + self.ready_timeout
        self.states_seen = []
        while True:
            st = self._request("sRN", "STlms").reader().u16()
            if not self.states_seen or self.states_seen[-1][0] != st:
                self.states_seen.append((st, STATUS_NAMES.get(st, "unknown")))
                log.info("LMS100 state %d (%s)", st, STATUS_NAMES.get(st, "unknown"))
            if st == 7:
                return
            if time.monotonic() >= deadline:
                seen = " -> ".join(f"{s} ({n})" for s, n in self.states_seen)
                raise DeviceNotReady(f"LMS100 not measuring (state 7) after "
                                     f"{self.ready_timeout} s; states seen: {seen}",
                                     self.states_seen)
            time.sleep(self.poll_interval)

    def _send(self, data: bytes) -> None:
        sock = self._sock
        if sock is None:
            raise ConnectionLost("LMS100Client is not connected")
        if self._error is not None:
            raise self._error
        try:
            with self._send_lock:
                sock.sendall(data)
        except OSError as e:
            err = ConnectionLost(f"send to LMS100 {self.host}:{self.port} failed: {e}")
            self._fail(err)
            raise err from e

    def _request(self, cmd_type: str, name: str, params: Sequence[Param] = (),
                 timeout: float | None = None) -> Telegram:
        want = ANSWER_TYPE[cmd_type]
        desc = f"{cmd_type} {name}"
        data = encode_telegram(self.dialect, cmd_type, name, params)
        limit = self.timeout if timeout is None else timeout
        with self._req_lock:
            with self._cond:
                stale = [t for t in self._answers if (t.cmd_type, t.name) == (want, name)]
                for t in stale:
                    self._answers.remove(t)
            self._send(data)
            deadline = time.monotonic() + limit
            with self._cond:
                while True:
                    while self._answers:
                        tel = self._answers.popleft()
                        if tel.cmd_type == want and tel.name == name:
                            return tel
                        if tel.cmd_type == "sFA":
                            try:
                                code = tel.error_code()
                            except ProtocolError:
                                code = 6
                            raise DeviceError.from_sfa(code, desc)
                        self.skipped_answers += 1
                        log.debug("skipping %s %s while waiting for the answer to %s",
                                  tel.cmd_type, tel.name, desc)
                    if self._error is not None:
                        raise self._error
                    left = deadline - time.monotonic()
                    if left <= 0:
                        raise NoAnswer(f"laser (SICK LMS100) at {self.host}:{self.port} did not "
                                       f"answer {desc} within {limit} s (timeout)")
                    self._cond.wait(left)

    def _fail(self, err: RealRobotError) -> None:
        with self._cond:
            if self._error is None:
                self._error = err
            self._cond.notify_all()

    def _run(self, sock: socket.socket, stop: threading.Event) -> None:
        buf = self._buffer
        while not stop.is_set():
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            except OSError as e:
                if not stop.is_set():
                    self._fail(ConnectionLost(f"LMS100 {self.host}:{self.port} link failed: {e}"))
                return
            if not data:
                if not stop.is_set():
                    self._fail(ConnectionLost(f"LMS100 {self.host}:{self.port} closed the "
                                              f"connection"))
                return
            now = time.monotonic()
            for payload in buf.feed(data):
                self._dispatch(payload, now)

    def _dispatch(self, payload: bytes, now: float) -> None:
        try:
            tel = parse_telegram(payload, self.dialect)
        except ProtocolError as e:
            self.bad_frames += 1
            log.debug("bad frame dropped: %s", e)
            return
        if tel.name == "LMDscandata" and tel.cmd_type in ("sSN", "sRA"):
            try:
                scan = decode_scandata(payload, self.dialect)
            except ProtocolError as e:
                self.bad_scans += 1
                log.debug("bad scan dropped: %s", e)
                return
            scan = replace(scan, received_at=now)
            if tel.cmd_type == "sRA":
                with self._cond:
                    self._answers.append(tel)
                    self._cond.notify_all()
                return
            with self._cond:
                if self._seq > self._returned_seq:
                    self.scans_skipped += 1
                self._seq += 1
                self._latest = scan
                self._last_scan_time = now
                self._cond.notify_all()
            return
        if tel.cmd_type == "sSN":
            log.debug("event %s ignored", tel.name)
            return
        with self._cond:
            self._answers.append(tel)
            self._cond.notify_all()

    def _wait_scan(self, wait: float) -> Scan | None:
        deadline = time.monotonic() + wait
        with self._cond:
            while True:
                if self._seq > self._returned_seq and self._latest is not None:
                    self._returned_seq = self._seq
                    return self._latest
                if self._error is not None or self._sock is None:
                    return None
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)

    def _disconnect(self) -> None:
        self._stop_evt.set()
        sock, self._sock = self._sock, None
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            sock.close()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None
        self._started = False

    def _recover(self, why: str) -> Scan:
        last: Exception | None = None
        for k in range(self.max_reconnects):
            delay = min(self.backoff_initial * (2.0 ** k), self.backoff_max)
            log.warning("LMS100 %s:%d: reconnect attempt %d/%d in %.2f s", self.host, self.port,
                        k + 1, self.max_reconnects, delay)
            time.sleep(delay)
            self._disconnect()
            try:
                self.connect()
                self.start()
            except RealRobotError as e:
                last = e
                log.warning("LMS100 reconnect attempt %d failed: %s", k + 1, e)
                continue
            self.reconnects += 1
            scan = self._wait_scan(max(self.scan_timeout, 2.0 / max(self._freq(), 1.0)))
            if scan is not None:
                log.info("LMS100 %s:%d: scan stream recovered after %d attempt(s)", self.host,
                         self.port, k + 1)
                return scan
            last = ScanTimeout(f"no scan after reconnecting ({why})")
        raise ScanTimeout(f"LMS100 at {self.host}:{self.port}: {why}; "
                          f"{self.max_reconnects} reconnect attempts failed (last: {last})")

    def _freq(self) -> float:
        return self.scan_config.frequency_hz if self.scan_config else 25.0
