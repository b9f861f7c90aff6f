"""Loopback emulators of the SICK LMS100 (SOPAS over TCP) and the Pioneer 3-DX (ARCOS over TCP
and over a pseudo-terminal), with fault injection.

Both are driven by a :class:`~acslam_gym.envs.real.world.World` (default: a
:class:`~acslam_gym.envs.real.world.SquareRoomWorld`); pass the same world object to both to get a
consistent robot + laser. Servers run in one background thread each, bind only to 127.0.0.1 on
an ephemeral port, loop with short timeouts and stop within a fraction of a second::

    world = SquareRoomWorld()
    with FakePioneer(world) as robot, FakeLMS100(world) as laser:
        with ArcosClient(robot.url) as base, LMS100Client(*laser.address) as lms:
            base.set_velocity(0.2, 0.0)
            scan = lms.read_scan()

Timing (defaults match the devices): SIPs every 100 ms, robot watchdog 2 s, scans at 50 Hz
(0.5 deg, 541 points) or 25 Hz (0.25 deg, 1081 points). When the laser's thread was not
scheduled for a while (a loaded machine), it sends the scans it missed at once (up to 10),
so the average scan rate holds, as on the device, where the network delays but the mirror
keeps turning.
"""

from __future__ import annotations

import collections
import logging
import math
import os
import selectors
import socket
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from acslam_gym.angles import wrap_angle

from .arcos import (
    P3DX_SH,
    ArcosBuffer,
    Command,
    RobotParams,
    decode_command,
    encode_packet,
    encode_sip,
    encode_sync2_reply,
)
from .errors import ProtocolError
from .lms100 import (
    DEFAULT_PASSWORD,
    Channel,
    DeviceTime,
    encode_scandata,
)
from .sopas import (
    ANSWER_TYPE,
    COLA_A,
    Param,
    Telegram,
    encode_payload,
    frame_cola_a,
    frame_cola_b,
    make_buffer,
    normalize_dialect,
    parse_telegram,
)
from .world import LockedWorld, SquareRoomWorld, World, locked

__all__ = ["ArcosFaults", "FakeLMS100", "FakePioneer", "LmsFaults", "ReceivedCommand"]

log = logging.getLogger(__name__)

_LOOPBACK = "127.0.0.1"
#: Scans a late FakeLMS100 thread produces at once to keep its rate (0.2 s at 50 Hz).
_MAX_SCAN_CATCH_UP = 10


class _Outbox:
    """Outgoing byte queue applying delay, merging, garbage and splitting faults."""

    def __init__(self, rng: np.random.Generator, *, split: bool = False, merge: bool = False,
                 garbage_prob: float = 0.0, delay_s: float = 0.0,
                 merge_window: float = 0.06) -> None:
        self.rng = rng
        self.split = split
        self.merge = merge
        self.garbage_prob = garbage_prob
        self.delay_s = delay_s
        self.merge_window = merge_window
        self._q: collections.deque[tuple[float, bytes]] = collections.deque()

    def put(self, data: bytes, now: float) -> None:
        due = now + self.delay_s
        if self.merge:
            due = (math.floor(due / self.merge_window) + 1) * self.merge_window
        if self._q:
            due = max(due, self._q[-1][0])
        if self.garbage_prob and self.rng.random() < self.garbage_prob:
            n = int(self.rng.integers(1, 9))
            data = self.rng.integers(0, 256, n, dtype=np.uint8).tobytes() + data
        self._q.append((due, data))

    def next_due(self) -> float | None:
        return self._q[0][0] if self._q else None

    def clear(self) -> None:
        self._q.clear()

    def pop_due(self, now: float) -> list[bytes]:
        items: list[bytes] = []
        while self._q and self._q[0][0] <= now:
            items.append(self._q.popleft()[1])
        if not items:
            return []
        if self.merge:
            items = [b"".join(items)]
        if not self.split:
            return items
        out: list[bytes] = []
        for blob in items:
            if len(blob) < 2:
                out.append(blob)
                continue
            k = int(self.rng.integers(1, min(5, len(blob) - 1) + 1))
            cuts = np.sort(self.rng.choice(np.arange(1, len(blob)), size=k, replace=False))
            prev = 0
            for c in cuts.tolist():
                out.append(blob[prev:c])
                prev = c
            out.append(blob[prev:])
        return out


# ============================================================================================
# LMS100


@dataclass
class LmsFaults:
    """Fault injection of :class:`FakeLMS100` (all off by default)."""

    split_frames: bool = False  #: each write is cut into 2..6 pieces sent ~1 ms apart
    merge_frames: bool = False  #: frames are held and written several at once
    garbage_prob: float = 0.0  #: probability of random bytes before a frame
    bad_checksum_prob: float = 0.0  #: CoLa-B: wrong checksum; CoLa-A: a corrupted character
    drop_prob: float = 0.0  #: probability that a streamed scan is not sent
    delay_s: float = 0.0  #: every frame is sent this much later
    disconnect_after_scans: int | None = None  #: close mid-frame after N scans (once)
    stall_after_scans: int | None = None  #: stop streaming after N scans (once) ...
    stall_s: float | None = None  #: ... for this long (None: until a new connection streams)
    not_ready_s: float = 0.0  #: STlms runs 4 -> 5 -> 6 for this long after LMCstartmeas
    config_change_s: float = 30.0  #: no data for this long after mLMPsetscancfg
    duplicate_answers: bool = False  #: every answer is sent twice
    interleave: bool = False  #: an sSN LIDoutputstate event + a stray answer before answers
    errors: dict[str, int] = field(default_factory=dict)  #: command name -> sFA code


class _SfaError(Exception):
    def __init__(self, code: int) -> None:
        self.code = code


@dataclass
class _LmsConn:
    sock: socket.socket
    ident: int
    outbox: _Outbox
    buffer: Any
    level: int = 0
    streaming: bool = False
    remission: bool = False
    rssi_16bit: bool = True
    name_block: bool = False
    comment_block: bool = False
    time_block: bool = False
    interval: int = 1
    scans_sent: int = 0


class _LoopbackServer:
    """What both emulators share: a listening socket on 127.0.0.1, one background thread
    running ``_run``, and the context-manager protocol around ``start`` / ``stop``."""

    _listen: socket.socket | None
    _thread: threading.Thread | None
    _stop: threading.Event
    _req_port: int

    def _listen_on_loopback(self, backlog: int) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((_LOOPBACK, self._req_port))
        s.listen(backlog)
        s.setblocking(False)
        self._listen = s

    def _start_thread(self, name: str) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _stop_thread(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None

    def _close_listener(self) -> None:
        if self._listen is not None:
            self._listen.close()
            self._listen = None

    def _accept_client(self) -> socket.socket | None:
        """Accept a pending client (None if there is none): no Nagle, 1 s timeout."""
        assert self._listen is not None
        try:
            sock, _ = self._listen.accept()
        except (BlockingIOError, OSError):
            return None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(1.0)
        return sock

    @staticmethod
    def _close_socket(sock: socket.socket, sel: selectors.BaseSelector | None) -> None:
        """Unregister ``sock`` from ``sel`` (if given and registered) and close it."""
        if sel is not None:
            try:
                sel.unregister(sock)
            except (KeyError, ValueError):
                pass
        try:
            sock.close()
        except OSError:
            pass

    @staticmethod
    def _shutdown_socket(sock: socket.socket | None) -> None:
        """Shut ``sock`` down both ways (safe from any thread; the loop then sees EOF)."""
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def _run(self) -> None:  # pragma: no cover - every emulator defines its loop
        raise NotImplementedError

    def start(self):  # pragma: no cover - every emulator defines its start-up
        raise NotImplementedError

    def stop(self) -> None:  # pragma: no cover - every emulator defines its shut-down
        raise NotImplementedError

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class FakeLMS100(_LoopbackServer):
    """A fake LMS100 serving SOPAS (one dialect) on 127.0.0.1.

    Implements SetAccessMode, LMPscancfg, mLMPsetscancfg, LMPoutputRange, LMDscandatacfg,
    LMCstartmeas/LMCstopmeas, STlms, Run, ``sEN LMDscandata`` (streaming) and
    ``sRN LMDscandata`` (poll). One client at a time; a new connection replaces the old one.
    Scans are ray-cast in ``world`` over SICK angles -45..225 deg (robot -135..135 deg).

    Args:
        world: the world to scan (shared with a :class:`FakePioneer` for a full rig).
        dialect: ``"cola-a"`` or ``"cola-b"``.
        frequency_hz: 50 (0.5 deg, 541 points) or 25 (0.25 deg, 1081 points).
        faults: :class:`LmsFaults`.
        seed: seed of the fault/noise random generator.
        port: TCP port (0 = ephemeral).
        noise_std_m: Gaussian range noise.
        max_range_m: beyond this the device reports no echo (0).
    """

    def __init__(self, world: World | None = None, dialect: str = "cola-a", *,
                 frequency_hz: float = 50.0, faults: LmsFaults | None = None, seed: int = 0,
                 port: int = 0, noise_std_m: float = 0.0, max_range_m: float = 20.0,
                 password: int = DEFAULT_PASSWORD, device_name: str = "LMS100_EMU") -> None:
        if frequency_hz not in (25.0, 50.0):
            raise ValueError(f"LMS1xx scan frequency must be 25 or 50 Hz, got {frequency_hz}")
        self.world: LockedWorld = locked(world if world is not None else SquareRoomWorld())
        self.dialect = normalize_dialect(dialect)
        self.faults = faults or LmsFaults()
        # independent streams: per-scan fault decisions do not depend on thread timing
        self.rng = np.random.default_rng([seed, 1])
        self._link_rng = np.random.default_rng([seed, 2])
        self.noise_std_m = float(noise_std_m)
        self.max_range_m = float(max_range_m)
        self.password = int(password)
        self.device_name = device_name
        self._set_frequency(frequency_hz)
        self._req_port = int(port)
        self._listen: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._conn: _LmsConn | None = None
        self._conn_ids = 0
        self._boot = time.monotonic()
        self.measuring = False
        self._meas_start = 0.0
        self._ready_at = 0.0
        self._no_data_until = 0.0
        self._scan_counter = 0
        self._telegram_counter = 0
        self._stream_scans = 0
        self._stall_active = False
        self._stall_until: float | None = None
        self._stall_conn = -1
        self._stall_done = False
        self._disconnect_done = False
        self.scans_sent = 0
        self.connections = 0
        self.requests: collections.deque[tuple[str, str]] = collections.deque(maxlen=1000)

    def _set_frequency(self, f: float) -> None:
        self.frequency_hz = float(f)
        self.resolution = 5000 if f == 50.0 else 2500  # 1/10000 deg
        self.start_angle = -450000
        self.stop_angle = 2250000
        count = (self.stop_angle - self.start_angle) // self.resolution + 1
        sick_deg = (self.start_angle + self.resolution * np.arange(count)) / 10000.0
        self._angles = np.asarray(wrap_angle(np.deg2rad(sick_deg - 90.0)), dtype=np.float64)

    # ---- lifecycle ---------------------------------------------------------------------
    @property
    def address(self) -> tuple[str, int]:
        """(host, port) to connect to."""
        if self._listen is None:
            raise RuntimeError("FakeLMS100 is not started")
        return _LOOPBACK, self._listen.getsockname()[1]

    @property
    def port(self) -> int:
        """The bound TCP port."""
        return self.address[1]

    def start(self) -> FakeLMS100:
        """Bind and start the server thread."""
        if self._thread is not None:
            return self
        self._listen_on_loopback(4)
        self._start_thread("fake-lms100")
        return self

    def stop(self) -> None:
        """Stop the thread and close every socket."""
        self._stop_thread()
        self._drop_conn()
        self._close_listener()

    def drop_client(self) -> None:
        """Close the current client connection (from any thread)."""
        conn = self._conn
        self._shutdown_socket(None if conn is None else conn.sock)

    # ---- device state --------------------------------------------------------------------
    def state(self, now: float | None = None) -> int:
        """Current STlms state (7 = measuring)."""
        now = time.monotonic() if now is None else now
        if not self.measuring:
            return 6
        if now < self._ready_at:
            span = max(self._ready_at - self._meas_start, 1e-9)
            frac = (now - self._meas_start) / span
            return 4 if frac < 1 / 3 else 5 if frac < 2 / 3 else 6
        return 7

    # ---- server loop ---------------------------------------------------------------------
    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        assert self._listen is not None
        sel.register(self._listen, selectors.EVENT_READ, "listen")
        period = 1.0 / self.frequency_hz
        next_scan = time.monotonic() + period
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                wake = next_scan
                conn = self._conn
                if conn is not None:
                    due = conn.outbox.next_due()
                    if due is not None:
                        wake = min(wake, due)
                timeout = min(max(0.0, wake - now), 0.01)
                for key, _ in sel.select(timeout):
                    if key.data == "listen":
                        self._accept(sel)
                    else:
                        self._read(sel, key.fileobj)  # type: ignore[arg-type]
                now = time.monotonic()
                if now >= next_scan:
                    # a real scanner keeps its rate: scans missed while this thread was not
                    # scheduled are produced now (up to _MAX_SCAN_CATCH_UP, then resync)
                    period = 1.0 / self.frequency_hz
                    for _ in range(_MAX_SCAN_CATCH_UP):
                        self._produce_scan(next_scan)
                        next_scan += period
                        if next_scan > now:
                            break
                    if next_scan <= now:
                        next_scan = now + period
                self._flush(time.monotonic(), sel)
        except Exception:  # pragma: no cover - a bug in the emulator must not hang tests
            log.exception("FakeLMS100 server loop crashed")
        finally:
            sel.close()

    def _accept(self, sel: selectors.BaseSelector) -> None:
        sock = self._accept_client()
        if sock is None:
            return
        self._drop_conn(sel)
        self._conn_ids += 1
        self.connections += 1
        f = self.faults
        self._conn = _LmsConn(sock=sock, ident=self._conn_ids,
                              outbox=_Outbox(self._link_rng, split=f.split_frames,
                                             merge=f.merge_frames, garbage_prob=f.garbage_prob,
                                             delay_s=f.delay_s),
                              buffer=make_buffer(self.dialect))
        sel.register(sock, selectors.EVENT_READ, "client")
        log.debug("FakeLMS100: client %d connected", self._conn_ids)

    def _drop_conn(self, sel: selectors.BaseSelector | None = None) -> None:
        conn, self._conn = self._conn, None
        if conn is not None:
            self._close_socket(conn.sock, sel)

    def _read(self, sel: selectors.BaseSelector, sock: socket.socket) -> None:
        conn = self._conn
        if conn is None or conn.sock is not sock:
            try:
                sel.unregister(sock)
            except (KeyError, ValueError):
                pass
            return
        try:
            data = sock.recv(65536)
        except OSError:
            data = b""
        if not data:
            self._drop_conn(sel)
            return
        now = time.monotonic()
        for payload in conn.buffer.feed(data):
            self._handle(conn, payload, now)

    def _flush(self, now: float, sel: selectors.BaseSelector) -> None:
        conn = self._conn
        if conn is None:
            return
        pieces = conn.outbox.pop_due(now)
        for i, piece in enumerate(pieces):
            try:
                conn.sock.sendall(piece)
            except OSError:
                self._drop_conn(sel)
                return
            if self.faults.split_frames and i + 1 < len(pieces):
                time.sleep(0.001)

    # ---- telegrams -----------------------------------------------------------------------
    def _frame(self, payload: bytes, corruptible: bool = False) -> bytes:
        f = self.faults
        bad = corruptible and f.bad_checksum_prob and self.rng.random() < f.bad_checksum_prob
        if self.dialect == COLA_A:
            if bad and len(payload) > 20:
                i = int(self.rng.integers(16, len(payload)))
                payload = payload[:i] + b"Z" + payload[i + 1:]
            return frame_cola_a(payload)
        frame = frame_cola_b(payload)
        if bad:
            frame = frame[:-1] + bytes([frame[-1] ^ 0x5A])
        return frame

    def _send(self, conn: _LmsConn, cmd_type: str, name: str, params: list[Param],
              now: float) -> None:
        conn.outbox.put(self._frame(encode_payload(self.dialect, cmd_type, name,
                                                            params)), now)

    def _answer(self, conn: _LmsConn, tel: Telegram, now: float) -> None:
        f = self.faults
        ans = ANSWER_TYPE.get(tel.cmd_type)
        if ans is None:
            self._send(conn, "sFA", "", [Param("u16", 12)], now)
            return
        try:
            if tel.name in f.errors:
                raise _SfaError(f.errors[tel.name])
            frames = self._dispatch(conn, tel, now)
        except _SfaError as e:
            frames = [self._frame(encode_payload(self.dialect, "sFA", "",
                                                          [Param("u16", e.code)]))]
        except ProtocolError:
            frames = [self._frame(encode_payload(self.dialect, "sFA", "",
                                                          [Param("u16", 5)]))]
        if f.interleave:
            self._send(conn, "sSN", "LIDoutputstate",
                       [Param("u16", 0), Param("u32", 0)], now)
            self._send(conn, "sAN", "mEEwriteall", [Param("u8", 1)], now)
        for fr in frames:
            conn.outbox.put(fr, now)
            if f.duplicate_answers:
                conn.outbox.put(fr, now)

    def _handle(self, conn: _LmsConn, payload: bytes, now: float) -> None:
        try:
            tel = parse_telegram(payload, self.dialect)
        except ProtocolError:
            self._send(conn, "sFA", "", [Param("u16", 12)], now)
            return
        self.requests.append((tel.cmd_type, tel.name))
        self._answer(conn, tel, now)

    def _dispatch(self, conn: _LmsConn, tel: Telegram, now: float) -> list[bytes]:
        key = (tel.cmd_type, tel.name)
        r = tel.reader()
        ans = ANSWER_TYPE[tel.cmd_type]

        def reply(*params: Param) -> list[bytes]:
            return [self._frame(encode_payload(self.dialect, ans, tel.name,
                                                        list(params)))]

        def need_login(code: int = 1) -> None:
            if conn.level < 3:
                raise _SfaError(code)

        if key == ("sMN", "SetAccessMode"):
            level, pw = r.u8(), r.u32()
            ok = level == 3 and pw == self.password
            conn.level = 3 if ok else 0
            return reply(Param("u8", int(ok)))
        if key == ("sRN", "LMPscancfg"):
            return reply(Param("u32", int(self.frequency_hz * 100)), Param("u16", 1),
                         Param("u32", self.resolution), Param("i32", self.start_angle),
                         Param("i32", self.stop_angle))
        if key == ("sMN", "mLMPsetscancfg"):
            need_login()
            freq, sectors, res, start, stop = r.u32(), r.i16(), r.u32(), r.i32(), r.i32()
            pairs = {5000: 5000, 2500: 2500}
            bad_f = freq not in pairs
            bad_r = res not in pairs.values()
            status = 3 if bad_f and bad_r else 1 if bad_f else 2 if bad_r else 0
            if status == 0 and pairs[freq] != res:
                status = 5
            if status == 0 and (start, stop, sectors) != (self.start_angle, self.stop_angle, 1):
                status = 4
            if status == 0:
                self._set_frequency(freq / 100.0)
                self._no_data_until = now + self.faults.config_change_s
            return reply(Param("u8", status), Param("u32", int(self.frequency_hz * 100)),
                         Param("i16", 1), Param("u32", self.resolution),
                         Param("i32", self.start_angle), Param("i32", self.stop_angle))
        if key == ("sRN", "LMPoutputRange"):
            return reply(Param("u16", 1), Param("u32", self.resolution),
                         Param("i32", self.start_angle), Param("i32", self.stop_angle))
        if key == ("sWN", "LMDscandatacfg"):
            need_login(10)
            v = [r.u8() for _ in range(11)] + [r.i16()]
            conn.remission, conn.rssi_16bit = bool(v[2]), bool(v[3])
            conn.name_block, conn.comment_block, conn.time_block = (bool(v[8]), bool(v[9]),
                                                                    bool(v[10]))
            conn.interval = max(1, v[11])
            return reply()
        if key == ("sMN", "LMCstartmeas"):
            need_login()
            if not self.measuring:
                self.measuring = True
                self._meas_start = now
                self._ready_at = now + self.faults.not_ready_s
            return reply(Param("u8", 0))
        if key == ("sMN", "LMCstopmeas"):
            need_login()
            self.measuring = False
            return reply(Param("u8", 0))
        if key == ("sRN", "STlms"):
            return reply(Param("u16", self.state(now)), Param("u8", 0), Param("str", "00:00:00"),
                         Param("str", "01.01.06"), Param("u16", 0), Param("u16", 0),
                         Param("u16", 0))
        if key == ("sMN", "Run"):
            conn.level = 0
            return reply(Param("u8", 1))
        if key == ("sEN", "LMDscandata"):
            on = r.u8()
            conn.streaming = bool(on)
            if on and self._stall_active and self._stall_until is None and (
                    conn.ident != self._stall_conn):
                self._stall_active = False
            return reply(Param("u8", on))
        if key == ("sRN", "LMDscandata"):
            if self.state(now) != 7:
                raise _SfaError(4)
            self._scan_counter += 1
            return [self._frame(self._scan_payload(conn, now, "sRA"))]
        raise _SfaError(2 if tel.cmd_type == "sMN" else 15 if tel.cmd_type == "sEN" else 3)

    # ---- scans -----------------------------------------------------------------------------
    def _scan_payload(self, conn: _LmsConn, now: float, command: str) -> bytes:
        ranges = self.world.scan(self._angles)
        if self.noise_std_m:
            ranges = ranges + self.rng.normal(0.0, self.noise_std_m, ranges.shape)
        ok = np.isfinite(ranges) & (ranges > 0) & (ranges <= self.max_range_m)
        raw = np.where(ok, np.clip(np.rint(np.where(ok, ranges, 0.0) * 1000.0), 16, 65535), 0)
        raw = raw.astype(np.int64)
        ch16 = [Channel("DIST1", 1.0, 0.0, self.start_angle, self.resolution, raw, 16)]
        ch8: list[Channel] = []
        if conn.remission:
            rssi = np.where(raw > 0, 200, 0).astype(np.int64)
            if conn.rssi_16bit:
                ch16.append(Channel("RSSI1", 1.0, 0.0, self.start_angle, self.resolution,
                                    rssi, 16))
            else:
                ch8.append(Channel("RSSI1", 1.0, 0.0, self.start_angle, self.resolution,
                                   rssi, 8))
        t_us = int((now - self._boot) * 1e6)
        dev_time = None
        if conn.time_block:
            g = time.gmtime()
            dev_time = DeviceTime(g.tm_year, g.tm_mon, g.tm_mday, g.tm_hour, g.tm_min, g.tm_sec,
                                  int((time.time() % 1.0) * 1e6))
        self._telegram_counter += 1
        return encode_scandata(
            self.dialect, ch16, ch8, command=command, telegram_counter=self._telegram_counter,
            scan_counter=self._scan_counter, timestamp_us=t_us, transmission_us=t_us + 300,
            frequency_hz=self.frequency_hz, measurement_frequency_hz=36000.0,
            device_name=self.device_name if conn.name_block else None,
            comment="emulated" if conn.comment_block else None, device_time=dev_time)

    def _produce_scan(self, now: float) -> None:
        if self.state(now) != 7 or now < self._no_data_until:
            return
        self._scan_counter += 1
        f = self.faults
        if self._stall_active:
            if self._stall_until is not None and now >= self._stall_until:
                self._stall_active = False
            else:
                return
        conn = self._conn
        if conn is None or not conn.streaming or self._scan_counter % conn.interval:
            return
        if f.drop_prob and self.rng.random() < f.drop_prob:
            return
        frame = self._frame(self._scan_payload(conn, now, "sSN"), corruptible=True)
        if (f.disconnect_after_scans is not None and not self._disconnect_done
                and conn.scans_sent >= f.disconnect_after_scans):
            self._disconnect_done = True
            log.debug("FakeLMS100: injected disconnect mid-frame")
            try:
                for piece in conn.outbox.pop_due(float("inf")):
                    conn.sock.sendall(piece)
                conn.sock.sendall(frame[: len(frame) // 2])
                conn.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            return
        conn.outbox.put(frame, now)
        conn.scans_sent += 1
        self.scans_sent += 1
        self._stream_scans += 1
        if (f.stall_after_scans is not None and not self._stall_done
                and self._stream_scans >= f.stall_after_scans):
            self._stall_done = True
            self._stall_active = True
            self._stall_conn = conn.ident
            self._stall_until = None if f.stall_s is None else now + f.stall_s
            log.debug("FakeLMS100: injected stall")


# ============================================================================================
# Pioneer


@dataclass
class ArcosFaults:
    """Fault injection of :class:`FakePioneer` (all off by default)."""

    split_packets: bool = False  #: each write is cut into pieces sent ~1 ms apart
    merge_packets: bool = False  #: packets are held and written several at once
    garbage_prob: float = 0.0  #: probability of random bytes before a packet
    bad_checksum_prob: float = 0.0  #: probability of a SIP with a wrong checksum
    drop_prob: float = 0.0  #: probability that a SIP is not sent
    delay_s: float = 0.0  #: every packet is sent this much later
    disconnect_after_sips: int | None = None  #: TCP: close mid-packet after N SIPs (once)
    stop_sips_after: int | None = None  #: stop sending SIPs after N (link stays up)
    reset_after_sips: int | None = None  #: send 0xFF after N SIPs and drop the session (once)
    session_open: bool = False  #: start inside an open session that streams SIPs
    ignore_syncs: int = 0  #: the first N SYNC packets get no echo


@dataclass(frozen=True)
class ReceivedCommand:
    """A command the fake robot received: time (monotonic), number, argument."""

    t: float
    cmd: int
    arg: int | bytes | None


_SONAR_DEG = (90.0, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0)


class FakePioneer(_LoopbackServer):
    """A fake Pioneer 3-DX speaking ARCOS over TCP (``socket://127.0.0.1:PORT``) and a
    pseudo-terminal (:attr:`pty_path`), both served at once.

    Answers SYNC0/1/2 (three NUL-terminated strings), OPEN (bare or with int 1), CLOSE,
    ENABLE, VEL, RVEL, VEL2, STOP, E_STOP, SONAR, PULSE (others are recorded and ignored).
    While open it steps ``world`` every ``physics_dt`` with the commanded velocities (zero when
    the motors are disabled), integrates odometry from the world's motion and sends a SIP
    every ``sip_interval`` s. The watchdog stops the robot after ``watchdog_s`` without a
    client packet. Replies and SIPs go to the transport that sent the last packet. A TCP
    disconnect ends the session (motors off). Every command is recorded in :attr:`received`.
    """

    def __init__(self, world: World | None = None, *, tcp: bool = True, pty: bool = True,
                 sip_interval: float = 0.1, watchdog_s: float = 2.0, physics_dt: float = 0.02,
                 faults: ArcosFaults | None = None, seed: int = 0, name: str = "P3DX_EMU",
                 robot_class: str = "Pioneer", subclass: str = "p3dx-sh",
                 battery_v: float = 12.5, sonar: bool = True, port: int = 0,
                 params: RobotParams = P3DX_SH) -> None:
        if not (tcp or pty):
            raise ValueError("FakePioneer needs at least one transport (tcp or pty)")
        self.world: LockedWorld = locked(world if world is not None else SquareRoomWorld())
        self.use_tcp = tcp
        self.use_pty = pty
        self.sip_interval = float(sip_interval)
        self.watchdog_s = float(watchdog_s)
        self.physics_dt = float(physics_dt)
        self.faults = faults or ArcosFaults()
        # independent streams: per-SIP fault decisions do not depend on thread timing
        self.rng = np.random.default_rng([seed, 1])
        self._link_rng = np.random.default_rng([seed, 2])
        self.name, self.robot_class, self.subclass = name, robot_class, subclass
        self.battery_v = float(battery_v)
        self.sonar_on = sonar
        self.params = params
        self._req_port = int(port)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listen: socket.socket | None = None
        self._client: socket.socket | None = None
        self._pty_master: int | None = None
        self._pty_slave: int | None = None
        self.pty_path: str | None = None
        self._link = "pty" if pty else "tcp"
        f = self.faults
        self._outbox = _Outbox(self._link_rng, split=f.split_packets, merge=f.merge_packets,
                               garbage_prob=f.garbage_prob, delay_s=f.delay_s)
        self._buffers = {"tcp": ArcosBuffer(), "pty": ArcosBuffer()}
        self.received: collections.deque[ReceivedCommand] = collections.deque(maxlen=20000)
        self._ignore_syncs = f.ignore_syncs
        self.sync_step = 0
        self.opened = False
        self.motors_enabled = False
        self.estop = False
        self.vel_cmd = 0  # mm/s
        self.rotvel_cmd = 0  # deg/s
        self._vel2: tuple[float, float] | None = None
        self.odometry = (0.0, 0.0, 0.0)
        self.actual_velocity = (0.0, 0.0)
        self._prev_pose = self.world.pose()
        self._last_client = time.monotonic()
        self.watchdog_trips = 0
        self.sips_sent = 0
        self.sessions = 0
        self._sips_stopped = False
        self._reset_done = False
        self._disconnect_done = False
        if f.session_open:
            self._open(time.monotonic())

    # ---- lifecycle ---------------------------------------------------------------------
    @property
    def port(self) -> int:
        """The TCP port."""
        if self._listen is None:
            raise RuntimeError("FakePioneer has no TCP transport or is not started")
        return self._listen.getsockname()[1]

    @property
    def url(self) -> str:
        """``socket://127.0.0.1:PORT`` (TCP) or the pty path when TCP is off."""
        if self.use_tcp:
            return f"socket://{_LOOPBACK}:{self.port}"
        assert self.pty_path is not None
        return self.pty_path

    def start(self) -> FakePioneer:
        """Open the transports and start the robot thread."""
        if self._thread is not None:
            return self
        if self.use_tcp:
            self._listen_on_loopback(2)
        if self.use_pty:
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            self._pty_master, self._pty_slave = master, slave
            self.pty_path = os.ttyname(slave)
        self._start_thread("fake-pioneer")
        return self

    def stop(self) -> None:
        """Stop the thread and close every transport."""
        self._stop_thread()
        self._close_client()
        self._close_listener()
        for fd in (self._pty_master, self._pty_slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._pty_master = self._pty_slave = None

    # ---- inspection ----------------------------------------------------------------------
    def commands(self, cmd: int | None = None) -> list[ReceivedCommand]:
        """Received commands (all, or those with number ``cmd``)."""
        with self._lock:
            items = list(self.received)
        return items if cmd is None else [c for c in items if c.cmd == cmd]

    def stopped_after_motion(self) -> bool:
        """True if every nonzero velocity command was followed by a stop (STOP, ENABLE 0,
        E_STOP, CLOSE, or both VEL 0 and RVEL 0)."""
        with self._lock:
            items = list(self.received)
        last_motion = -1
        for i, c in enumerate(items):
            if c.cmd in (Command.VEL, Command.RVEL, Command.VEL2) and c.arg not in (0, None):
                last_motion = i
        if last_motion < 0:
            return True
        vel0 = rot0 = False
        for c in items[last_motion + 1:]:
            if c.cmd in (Command.STOP, Command.E_STOP) or (c.cmd == Command.ENABLE and c.arg == 0):
                return True
            if c.cmd == Command.VEL and c.arg == 0:
                vel0 = True
            if c.cmd == Command.RVEL and c.arg == 0:
                rot0 = True
            if vel0 and rot0:
                return True
        return False

    def drop_client(self) -> None:
        """Close the TCP client connection (from any thread)."""
        self._shutdown_socket(self._client)

    # ---- loop ------------------------------------------------------------------------------
    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        if self._listen is not None:
            sel.register(self._listen, selectors.EVENT_READ, "listen")
        if self._pty_master is not None:
            sel.register(self._pty_master, selectors.EVENT_READ, "pty")
        last_tick = time.monotonic()
        next_sip = last_tick + self.sip_interval
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                wake = min(last_tick + self.physics_dt, next_sip)
                due = self._outbox.next_due()
                if due is not None:
                    wake = min(wake, due)
                for key, _ in sel.select(min(max(0.0, wake - now), 0.01)):
                    if key.data == "listen":
                        self._accept(sel)
                    elif key.data == "pty":
                        self._read_pty()
                    else:
                        self._read_tcp(sel)
                now = time.monotonic()
                if now - last_tick >= self.physics_dt:
                    self._tick(now, min(now - last_tick, 0.2))
                    last_tick = now
                if now >= next_sip:
                    next_sip += self.sip_interval
                    if next_sip < now:
                        next_sip = now + self.sip_interval
                    if self.opened:
                        self._send_sip(now, sel)
                self._flush(time.monotonic(), sel)
        except Exception:  # pragma: no cover - a bug in the emulator must not hang tests
            log.exception("FakePioneer loop crashed")
        finally:
            sel.close()

    def _accept(self, sel: selectors.BaseSelector) -> None:
        sock = self._accept_client()
        if sock is None:
            return
        self._close_client(sel)
        self._client = sock
        self._buffers["tcp"].clear()
        self._link = "tcp"
        sel.register(sock, selectors.EVENT_READ, "client")

    def _close_client(self, sel: selectors.BaseSelector | None = None) -> None:
        c, self._client = self._client, None
        if c is None:
            return
        self._close_socket(c, sel)
        if self._link == "tcp":
            self._outbox.clear()
            if self.opened:  # like the vendor simulator: a dropped client ends the session
                self._close_session()

    def _read_tcp(self, sel: selectors.BaseSelector) -> None:
        c = self._client
        if c is None:
            return
        try:
            data = c.recv(4096)
        except OSError:
            data = b""
        if not data:
            self._close_client(sel)
            return
        self._link = "tcp"
        self._feed("tcp", data)

    def _read_pty(self) -> None:
        assert self._pty_master is not None
        try:
            data = os.read(self._pty_master, 4096)
        except (BlockingIOError, OSError):
            return
        if data:
            self._link = "pty"
            self._feed("pty", data)

    def _feed(self, link: str, data: bytes) -> None:
        now = time.monotonic()
        for pkt in self._buffers[link].feed(data):
            try:
                cmd = decode_command(pkt)
            except ProtocolError as e:
                log.debug("FakePioneer: bad command %s", e)
                continue
            self._last_client = now
            with self._lock:
                self.received.append(ReceivedCommand(now, cmd.cmd, cmd.arg))
            self._command(cmd.cmd, cmd.arg, now)

    def _write_now(self, data: bytes, sel: selectors.BaseSelector | None) -> bool:
        if self._link == "tcp":
            c = self._client
            if c is None:
                return False
            try:
                c.sendall(data)
            except OSError:
                self._close_client(sel)
                return False
            return True
        fd = self._pty_master
        if fd is None:
            return False
        view = memoryview(data)
        while view:
            try:
                n = os.write(fd, view)
            except (BlockingIOError, OSError):
                return False  # nobody reads the pty: drop, as a serial line would
            view = view[n:]
        return True

    def _flush(self, now: float, sel: selectors.BaseSelector) -> None:
        pieces = self._outbox.pop_due(now)
        for i, piece in enumerate(pieces):
            if not self._write_now(piece, sel):
                return
            if self.faults.split_packets and i + 1 < len(pieces):
                time.sleep(0.001)

    def _send(self, data: bytes, now: float) -> None:
        self._outbox.put(data, now)

    # ---- robot behaviour -------------------------------------------------------------------
    def _open(self, now: float) -> None:
        self.opened = True
        self.sync_step = 3
        self.sessions += 1
        self.odometry = (0.0, 0.0, 0.0)
        self._last_client = now
        self._prev_pose = self.world.pose()

    def _close_session(self) -> None:
        self.opened = False
        self.sync_step = 0
        self.motors_enabled = False
        self.vel_cmd = self.rotvel_cmd = 0
        self._vel2 = None

    def _command(self, cmd: int, arg: int | bytes | None, now: float) -> None:
        if not self.opened:
            if cmd in (0, 1, 2) and self._ignore_syncs > 0 and self.sync_step < 3:
                self._ignore_syncs -= 1
                return
            if cmd == 0:
                self._send(encode_packet(b"\x00"), now)
                self.sync_step = 1
            elif cmd == 1 and self.sync_step == 1 and arg is None:
                self._send(encode_packet(b"\x01"), now)
                self.sync_step = 2
            elif cmd == 2 and self.sync_step == 2 and arg is None:
                self._send(encode_sync2_reply(self.name, self.robot_class, self.subclass), now)
                self.sync_step = 3
            elif cmd == 1 and self.sync_step == 3 and arg in (None, 1):
                self._open(now)
            elif cmd in (1, 2):
                self.sync_step = 0
            return
        vmax = int(self.params.max_velocity_mm_s)
        wmax = int(self.params.max_rot_velocity_deg_s)
        if cmd == Command.CLOSE:
            self._close_session()
        elif cmd == Command.ENABLE:
            self.motors_enabled = bool(arg)
            if not self.motors_enabled:
                self.vel_cmd = self.rotvel_cmd = 0
                self._vel2 = None
        elif cmd == Command.VEL and isinstance(arg, int):
            self.vel_cmd = max(-vmax, min(vmax, arg))
            self._vel2 = None
        elif cmd == Command.RVEL and isinstance(arg, int):
            self.rotvel_cmd = max(-wmax, min(wmax, arg))
            self._vel2 = None
        elif cmd == Command.VEL2 and isinstance(arg, int):
            raw = arg & 0xFFFF
            left = ((raw >> 8) ^ 0x80) - 0x80
            right = ((raw & 0xFF) ^ 0x80) - 0x80
            d = self.params.vel2_divisor_mm_s
            self._vel2 = (left * d, right * d)
        elif cmd in (Command.STOP, Command.E_STOP):
            self.vel_cmd = self.rotvel_cmd = 0
            self._vel2 = None
        elif cmd == Command.SONAR:
            self.sonar_on = bool(arg)

    def _velocities(self) -> tuple[float, float]:
        if not (self.opened and self.motors_enabled) or self.estop:
            return 0.0, 0.0
        if self._vel2 is not None:
            left, right = self._vel2
            return (left + right) / 2000.0, (right - left) / 2.0 * self.params.diff_conv
        return self.vel_cmd / 1000.0, math.radians(self.rotvel_cmd)

    def _tick(self, now: float, dt: float) -> None:
        if self.opened and now - self._last_client > self.watchdog_s and (
                self.vel_cmd or self.rotvel_cmd or self._vel2):
            log.debug("FakePioneer: watchdog stop (%.1f s without a client packet)",
                      now - self._last_client)
            self.watchdog_trips += 1
            self.vel_cmd = self.rotvel_cmd = 0
            self._vel2 = None
        v, w = self._velocities()
        self.actual_velocity = (v, w)
        self.world.step(v, w, dt)
        if not self.opened:
            return
        x0, y0, t0 = self._prev_pose
        x1, y1, t1 = self.world.pose()
        self._prev_pose = (x1, y1, t1)
        c, s = math.cos(t0), math.sin(t0)
        dx, dy = c * (x1 - x0) + s * (y1 - y0), -s * (x1 - x0) + c * (y1 - y0)
        dth = float(wrap_angle(t1 - t0))
        ox, oy, oth = self.odometry
        co, so = math.cos(oth), math.sin(oth)
        self.odometry = (ox + co * dx - so * dy, oy + so * dx + co * dy,
                         float(wrap_angle(oth + dth)))

    def _send_sip(self, now: float, sel: selectors.BaseSelector) -> None:
        f = self.faults
        if self._sips_stopped:
            return
        if f.reset_after_sips is not None and not self._reset_done and (
                self.sips_sent >= f.reset_after_sips):
            self._reset_done = True
            log.debug("FakePioneer: injected microcontroller reset")
            self._send(encode_packet(b"\xff"), now)
            self._close_session()
            self.odometry = (0.0, 0.0, 0.0)
            return
        if f.stop_sips_after is not None and self.sips_sent >= f.stop_sips_after:
            self._sips_stopped = True
            log.debug("FakePioneer: injected SIP silence")
            return
        sip = self._sip_bytes()
        self.sips_sent += 1
        if f.disconnect_after_sips is not None and not self._disconnect_done and (
                self._link == "tcp" and self.sips_sent > f.disconnect_after_sips):
            self._disconnect_done = True
            for piece in self._outbox.pop_due(float("inf")):
                self._write_now(piece, sel)
            self._write_now(sip[: len(sip) // 2], sel)
            self._close_client(sel)
            return
        if f.drop_prob and self.rng.random() < f.drop_prob:
            return
        if f.bad_checksum_prob and self.rng.random() < f.bad_checksum_prob:
            sip = sip[:-1] + bytes([sip[-1] ^ 0x55])
        self._send(sip, now)

    def _sip_bytes(self) -> bytes:
        p = self.params
        v, w = self.actual_velocity
        half = w / p.diff_conv  # (R - L) / 2 in mm/s
        left, right = v * 1000.0 - half, v * 1000.0 + half
        x, y, th = self.odometry
        units = int(round(th / p.angle_rad_per_unit))
        units = ((units + 2048) % 4096) - 2048
        stalled = self.world.stalled() and v != 0.0
        sonar: dict[int, int] = {}
        if self.sonar_on:
            r = self.world.scan(np.deg2rad(np.asarray(_SONAR_DEG)))
            for i, rng in enumerate(r.tolist()):
                sonar[i] = int(min(5000.0, rng * 1000.0)) if math.isfinite(rng) else 5000
        flags = (0x0001 if self.motors_enabled else 0) | (0x0020 if self.estop else 0)
        dv = int(round(self.battery_v * 10))
        return encode_sip(x_mm=int(round(x * 1000 / p.distance_mm_per_unit)),
                          y_mm=int(round(y * 1000 / p.distance_mm_per_unit)),
                          theta_units=units, left_mm_s=int(round(left)),
                          right_mm_s=int(round(right)), battery_dv=dv,
                          stall_bumpers=0x0101 if stalled else 0, flags=flags, sonar=sonar,
                          moving=v != 0.0 or w != 0.0,
                          rot_vel_ddeg_s=int(round(math.degrees(w) * 10)))
