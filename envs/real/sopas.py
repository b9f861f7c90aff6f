"""SOPAS telegram framing and value coding for SICK LMS1xx: CoLa-A (ASCII) and CoLa-B (binary).

CoLa-A frame: ``STX text ETX``; tokens separated by one space; unsigned numbers in hex
(``1388`` = 5000), numbers with a leading ``+``/``-`` in decimal, negative replies as 32-bit
two's complement hex (``FFF92230`` = -450000), strings as ``<hex length> <chars>``, floats as
8 hex digits of the IEEE-754 single.

CoLa-B frame: ``02 02 02 02``, u32 BE payload length, payload, XOR of the payload bytes.
Payload = ``sXX Name `` in ASCII, then big-endian binary parameters without separators;
strings are u16 length + bytes; ``sFA`` carries a u16 code with no space before it.

The same :class:`Param` list encodes a request in either dialect; :func:`make_reader` gives a
reader with the same methods for either dialect, so one decoder serves both.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .errors import ProtocolError

__all__ = [
    "ANSWER_TYPE",
    "COLA_A",
    "COLA_B",
    "COLA_B_MARKER",
    "ETX",
    "MAX_FRAME_BYTES",
    "STX",
    "ColaABuffer",
    "ColaAReader",
    "ColaBBuffer",
    "ColaBReader",
    "Param",
    "Telegram",
    "encode_payload",
    "encode_telegram",
    "frame_cola_a",
    "frame_cola_b",
    "make_buffer",
    "make_reader",
    "normalize_dialect",
    "parse_telegram",
    "xor_checksum",
]

STX = 0x02
ETX = 0x03
COLA_A = "cola-a"
COLA_B = "cola-b"
COLA_B_MARKER = b"\x02\x02\x02\x02"
MAX_FRAME_BYTES = 64 * 1024  # bounded frame size (a 1141-point scan with RSSI is ~3.5 KB)

#: request type -> answer type
ANSWER_TYPE = {"sRN": "sRA", "sWN": "sWA", "sMN": "sAN", "sEN": "sEA"}

_BITS = {"u8": 8, "u16": 16, "u32": 32, "i8": 8, "i16": 16, "i32": 32}
_BIN = {"u8": ">B", "u16": ">H", "u32": ">I", "i8": ">b", "i16": ">h", "i32": ">i", "f32": ">f"}
_HEX_TOKEN = re.compile(rb"[0-9A-Fa-f]{1,8}\Z")
_DEC_TOKEN = re.compile(rb"[+-][0-9]{1,11}\Z")
_HEX_RUN = re.compile(rb"[0-9A-Fa-f]{1,8}(?: [0-9A-Fa-f]{1,8})*\Z")


def normalize_dialect(dialect: str) -> str:
    """Return ``"cola-a"`` or ``"cola-b"``; accepts e.g. ``"A"``, ``"cola_b"``, ``"CoLa-B"``."""
    d = str(dialect).strip().lower().replace("_", "-")
    if d in ("a", "cola-a", "colaa", "ascii"):
        return COLA_A
    if d in ("b", "cola-b", "colab", "binary"):
        return COLA_B
    raise ValueError(f"SOPAS dialect must be 'cola-a' or 'cola-b', got {dialect!r}")


def xor_checksum(payload: bytes | bytearray | memoryview) -> int:
    """CoLa-B checksum: XOR of all payload bytes."""
    if not payload:
        return 0
    return int(np.bitwise_xor.reduce(np.frombuffer(payload, dtype=np.uint8)))


def frame_cola_a(payload: bytes) -> bytes:
    """``STX payload ETX``; the payload must not contain STX or ETX."""
    payload = bytes(payload)
    if b"\x02" in payload or b"\x03" in payload:
        raise ValueError("a CoLa-A payload cannot contain STX (0x02) or ETX (0x03)")
    return b"\x02" + payload + b"\x03"


def frame_cola_b(payload: bytes) -> bytes:
    """``02020202 | u32 BE length | payload | XOR checksum``."""
    payload = bytes(payload)
    if len(payload) > MAX_FRAME_BYTES:
        raise ValueError(f"CoLa-B payload of {len(payload)} bytes exceeds {MAX_FRAME_BYTES}")
    return COLA_B_MARKER + len(payload).to_bytes(4, "big") + payload + bytes(
        [xor_checksum(payload)])


# --------------------------------------------------------------------------------------------
# parameters (writing)


@dataclass(frozen=True)
class Param:
    """One typed telegram parameter.

    ``kind`` is u8/u16/u32/i8/i16/i32/f32/str. In CoLa-A, integers are written in hex
    (``digits`` = minimum number of digits, negative values as two's complement of their width)
    unless ``dec`` is set (then ``+N``/``-N``); strings as ``<hex len> <chars>``. In CoLa-B,
    big-endian binary of the kind's width; strings as u16 length + bytes.
    """

    kind: str
    value: int | float | str | bytes
    dec: bool = False
    digits: int = 0

    def __post_init__(self) -> None:
        if self.kind in _BITS:
            bits = _BITS[self.kind]
            v = self.value
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ValueError(f"{self.kind} parameter needs an int, got {v!r}")
            lo, hi = ((-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if self.kind[0] == "i"
                      else (0, (1 << bits) - 1))
            if not lo <= int(v) <= hi:
                raise ValueError(f"{self.kind} parameter out of range {lo}..{hi}: {v}")
        elif self.kind == "f32":
            float(self.value)  # type: ignore[arg-type]
        elif self.kind == "str":
            if not isinstance(self.value, (str, bytes)):
                raise ValueError(f"str parameter needs str or bytes, got {self.value!r}")
        else:
            raise ValueError(f"unknown SOPAS parameter kind {self.kind!r}")

    def cola_a(self) -> bytes:
        """CoLa-A text of this parameter."""
        k = self.kind
        if k == "str":
            raw = self.value.encode("latin-1") if isinstance(self.value, str) else self.value
            if not raw:
                return b"0"
            return f"{len(raw):X} ".encode() + raw  # type: ignore[operator]
        if k == "f32":
            return struct.pack(">f", float(self.value)).hex().upper().encode()  # type: ignore[arg-type]
        v = int(self.value)  # type: ignore[arg-type]
        if self.dec:
            return f"{v:+d}".encode()
        if v < 0:
            v += 1 << _BITS[k]
        return f"{v:0{self.digits}X}".encode()

    def cola_b(self) -> bytes:
        """CoLa-B big-endian binary of this parameter."""
        if self.kind == "str":
            raw = self.value.encode("latin-1") if isinstance(self.value, str) else self.value
            return len(raw).to_bytes(2, "big") + raw  # type: ignore[arg-type]
        v = float(self.value) if self.kind == "f32" else int(self.value)  # type: ignore[arg-type]
        return struct.pack(_BIN[self.kind], v)


def encode_payload(dialect: str, cmd_type: str, name: str, params: Iterable[Param] = ()) -> bytes:
    """Telegram payload (no framing): ``cmd_type name params...``."""
    d = normalize_dialect(dialect)
    params = list(params)
    head = cmd_type.encode("ascii") + (b" " + name.encode("ascii") if name else b"")
    if d == COLA_A:
        return b" ".join([head, *(p.cola_a() for p in params)])
    if cmd_type == "sFA":  # binary error code directly after the type
        return head + b"".join(p.cola_b() for p in params)
    return head + (b" " + b"".join(p.cola_b() for p in params) if params else b"")


def encode_telegram(dialect: str, cmd_type: str, name: str, params: Iterable[Param] = ()) -> bytes:
    """A whole framed telegram in ``dialect``."""
    payload = encode_payload(dialect, cmd_type, name, params)
    return frame_cola_a(payload) if normalize_dialect(dialect) == COLA_A else frame_cola_b(payload)


# --------------------------------------------------------------------------------------------
# readers


class _Reader:
    """What both dialects' readers share: position, the telegram for errors, cloning."""

    label = ""

    def __init__(self, data: bytes, pos: int = 0, context: bytes | None = None) -> None:
        self._d = bytes(data)
        self._p = pos
        self._ctx = self._d if context is None else context

    def _err(self, msg: str) -> ProtocolError:
        return ProtocolError(f"{self.label}: {msg}", self._ctx)

    def clone(self):
        """An independent reader at the same position."""
        return type(self)(self._d, self._p, self._ctx)

    @property
    def context(self) -> bytes:
        """The whole telegram (shown in error messages)."""
        return self._ctx

    @property
    def at_end(self) -> bool:
        """True when every byte was consumed."""
        return self._p >= len(self._d)

    @property
    def remaining(self) -> int:
        """Bytes not yet consumed."""
        return max(0, len(self._d) - self._p)


class ColaAReader(_Reader):
    """Sequential reader of CoLa-A parameters (ASCII tokens separated by single spaces)."""

    dialect = COLA_A
    label = "CoLa-A"

    def token(self) -> bytes:
        """The next raw token."""
        d, p = self._d, self._p
        if p >= len(d):
            raise self._err("telegram ends early")
        j = d.find(b" ", p)
        if j < 0:
            j = len(d)
        if j == p:
            raise self._err(f"empty token at {p}")
        self._p = j + 1
        return d[p:j]

    def _int(self, bits: int, signed: bool) -> int:
        t = self.token()
        if _HEX_TOKEN.match(t):
            v = int(t, 16)
            if v >= 1 << bits:
                raise self._err(f"hex value {t.decode()} does not fit {bits} bits")
            if signed and v >= 1 << (bits - 1):
                v -= 1 << bits
            return v
        if _DEC_TOKEN.match(t):
            v = int(t)
            lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
            if not lo <= v <= hi:
                raise self._err(f"decimal value {v} outside {lo}..{hi}")
            return v
        raise self._err(f"bad number token {t!r}")

    def u8(self) -> int:
        """Unsigned 8-bit."""
        return self._int(8, False)

    def u16(self) -> int:
        """Unsigned 16-bit."""
        return self._int(16, False)

    def u32(self) -> int:
        """Unsigned 32-bit."""
        return self._int(32, False)

    def i8(self) -> int:
        """Signed 8-bit."""
        return self._int(8, True)

    def i16(self) -> int:
        """Signed 16-bit."""
        return self._int(16, True)

    def i32(self) -> int:
        """Signed 32-bit."""
        return self._int(32, True)

    def f32(self) -> float:
        """IEEE-754 single written as 8 hex digits (or a ``+``/``-`` decimal)."""
        t = self.token()
        if _HEX_TOKEN.match(t):
            return struct.unpack(">f", int(t, 16).to_bytes(4, "big"))[0]
        try:
            if t[:1] in (b"+", b"-"):
                return float(t)
        except ValueError:
            pass
        raise self._err(f"bad float token {t!r}")

    def fixed(self, n: int) -> bytes:
        """A fixed-width name such as ``DIST1`` (one token of ``n`` characters)."""
        t = self.token()
        if len(t) != n:
            raise self._err(f"expected {n} characters, got {t!r}")
        return t

    def string(self) -> str:
        """``<hex length> <chars>``."""
        n = self._int(16, False)
        d, p = self._d, self._p
        if n == 0:
            return ""
        if p + n > len(d):
            raise self._err(f"string of {n} characters runs past the end")
        s = d[p:p + n]
        p += n
        if p < len(d):
            if d[p:p + 1] != b" ":
                raise self._err("string not followed by a space")
            p += 1
        self._p = p
        return s.decode("latin-1")

    def values(self, count: int, bits: int) -> np.ndarray:
        """``count`` unsigned values of ``bits`` bits (hex tokens) as an int64 array."""
        if count == 0:
            return np.zeros(0, dtype=np.int64)
        d, p = self._d, self._p
        parts = d[p:].split(b" ", count)
        if len(parts) < count:
            raise self._err(f"{count} values announced, only {len(parts)} tokens left")
        if len(parts) > count:
            rest = len(parts[count])
            end, newpos = len(d) - rest - 1, len(d) - rest
        else:
            end = newpos = len(d)
        if _HEX_RUN.match(d, p, end):
            arr = np.array([int(t, 16) for t in parts[:count]], dtype=np.int64)
            self._p = newpos
        else:  # slow path: decimal tokens, or raise on the bad token
            arr = np.array([self._int(bits, False) for _ in range(count)], dtype=np.int64)
        if arr.size and int(arr.max()) >= 1 << bits:
            raise self._err(f"channel value {int(arr.max())} does not fit {bits} bits")
        return arr


class ColaBReader(_Reader):
    """Sequential reader of CoLa-B big-endian binary parameters."""

    dialect = COLA_B
    label = "CoLa-B"

    def _take(self, fmt: str, size: int) -> int | float:
        p = self._p
        if p + size > len(self._d):
            raise self._err(f"telegram ends early ({size} bytes needed at {p}, "
                            f"{len(self._d) - p} left)")
        self._p = p + size
        return struct.unpack_from(fmt, self._d, p)[0]

    def u8(self) -> int:
        """Unsigned 8-bit."""
        return int(self._take(">B", 1))

    def u16(self) -> int:
        """Unsigned 16-bit."""
        return int(self._take(">H", 2))

    def u32(self) -> int:
        """Unsigned 32-bit."""
        return int(self._take(">I", 4))

    def i8(self) -> int:
        """Signed 8-bit."""
        return int(self._take(">b", 1))

    def i16(self) -> int:
        """Signed 16-bit."""
        return int(self._take(">h", 2))

    def i32(self) -> int:
        """Signed 32-bit."""
        return int(self._take(">i", 4))

    def f32(self) -> float:
        """IEEE-754 single."""
        return float(self._take(">f", 4))

    def fixed(self, n: int) -> bytes:
        """``n`` raw bytes (e.g. a channel name)."""
        p = self._p
        if p + n > len(self._d):
            raise self._err(f"telegram ends early ({n} bytes needed at {p})")
        self._p = p + n
        return self._d[p:p + n]

    def string(self) -> str:
        """u16 length + bytes."""
        n = self.u16()
        return self.fixed(n).decode("latin-1")

    def values(self, count: int, bits: int) -> np.ndarray:
        """``count`` unsigned big-endian values of ``bits`` (8 or 16) bits."""
        size = bits // 8
        p = self._p
        if p + count * size > len(self._d):
            raise self._err(f"{count} values of {bits} bits need {count * size} bytes, "
                            f"{len(self._d) - p} left")
        dt = ">u2" if size == 2 else ">u4" if size == 4 else "u1"
        arr = np.frombuffer(self._d, dtype=dt, count=count, offset=p).astype(np.int64)
        self._p = p + count * size
        return arr


def make_reader(dialect: str, data: bytes, context: bytes | None = None
                ) -> ColaAReader | ColaBReader:
    """A parameter reader for ``dialect`` over ``data``."""
    d = normalize_dialect(dialect)
    return ColaAReader(data, context=context) if d == COLA_A else ColaBReader(data, context=context)


@dataclass(frozen=True)
class Telegram:
    """A split telegram: command type (``sRA``...), name (``""`` for ``sFA``) and the body."""

    dialect: str
    cmd_type: str
    name: str
    body: bytes
    payload: bytes

    def reader(self) -> ColaAReader | ColaBReader:
        """Reader over the parameters."""
        return make_reader(self.dialect, self.body, context=self.payload)

    def error_code(self) -> int:
        """The code of an ``sFA`` telegram."""
        if self.cmd_type != "sFA":
            raise ValueError(f"not an sFA telegram: {self.cmd_type}")
        if self.dialect == COLA_B:
            b = self.body
            if len(b) == 3 and b[:1] == b" ":
                b = b[1:]
            if len(b) != 2:
                raise ProtocolError("CoLa-B sFA needs a u16 code", self.payload)
            return int.from_bytes(b, "big")
        return self.reader().u16()


_TYPE_RE = re.compile(rb"s[A-Z]{2}\Z")


def parse_telegram(payload: bytes, dialect: str) -> Telegram:
    """Split a payload into type, name and parameter body; :class:`ProtocolError` if it is
    not a SOPAS telegram."""
    d = normalize_dialect(dialect)
    payload = bytes(payload)
    head = payload[:3]
    if not _TYPE_RE.match(head):
        raise ProtocolError("not a SOPAS telegram (expected 'sXX')", payload, 0)
    ctype = head.decode("ascii")
    if ctype == "sFA":
        body = payload[3:]
        if d == COLA_A:
            body = body[1:] if body[:1] == b" " else body
        return Telegram(d, ctype, "", body, payload)
    if len(payload) == 3:
        return Telegram(d, ctype, "", b"", payload)
    if payload[3:4] != b" ":
        raise ProtocolError("SOPAS command type not followed by a space", payload, 3)
    j = payload.find(b" ", 4)
    raw_name = payload[4:] if j < 0 else payload[4:j]
    if not raw_name or not raw_name.isascii() or not raw_name.replace(b"_", b"").isalnum():
        raise ProtocolError("bad SOPAS command name", payload, 4)
    body = b"" if j < 0 else payload[j + 1:]
    return Telegram(d, ctype, raw_name.decode("ascii"), body, payload)


# --------------------------------------------------------------------------------------------
# streaming buffers


def _plausible(payload: bytes | bytearray) -> bool:
    return len(payload) >= 3 and payload[0] == 0x73 and 0x41 <= payload[1] <= 0x5A and (
        0x41 <= payload[2] <= 0x5A)


class ColaABuffer:
    """Streaming CoLa-A frame splitter: joins split frames, splits merged ones, skips garbage.

    A frame is STX, text without STX/ETX, ETX; the last STX before an ETX starts the frame
    (garbage may hold a stray STX). Frames whose text does not start with ``sXX`` are dropped
    and counted; an unterminated frame longer than ``max_frame`` bytes is discarded.
    """

    dialect = COLA_A

    def __init__(self, max_frame: int = MAX_FRAME_BYTES) -> None:
        self._buf = bytearray()
        self.max_frame = max_frame
        self.frames = 0
        self.garbage_bytes = 0
        self.dropped_frames = 0

    def __len__(self) -> int:
        return len(self._buf)

    def clear(self) -> None:
        """Forget buffered bytes."""
        self._buf.clear()

    def feed(self, data: bytes | bytearray | memoryview) -> list[bytes]:
        """Append ``data``; return the payloads (text between STX and ETX) now complete."""
        buf = self._buf
        buf += data
        out: list[bytes] = []
        while True:
            s = buf.find(b"\x02")
            if s < 0:
                self.garbage_bytes += len(buf)
                buf.clear()
                break
            e = buf.find(b"\x03", s + 1)
            if e < 0:
                if s:
                    self.garbage_bytes += s
                    del buf[:s]
                last = buf.rfind(b"\x02")
                if last > 0:
                    self.garbage_bytes += last
                    del buf[:last]
                if len(buf) > self.max_frame:
                    self.dropped_frames += 1
                    self.garbage_bytes += len(buf)
                    buf.clear()
                break
            s = buf.rfind(b"\x02", 0, e)
            self.garbage_bytes += s
            payload = bytes(buf[s + 1:e])
            del buf[:e + 1]
            if _plausible(payload) and len(payload) <= self.max_frame:
                self.frames += 1
                out.append(payload)
            else:
                self.dropped_frames += 1
                self.garbage_bytes += len(payload) + 2
        return out


class ColaBBuffer:
    """Streaming CoLa-B frame splitter with resync on the ``02 02 02 02`` marker.

    Frames with a bad XOR checksum, an implausible length (0 or > ``max_frame``) or a payload
    not starting with ``sXX`` are dropped and counted (resync one byte after the false marker).
    When the frame at the head is still incomplete but a complete valid frame starts later in
    the buffer, the head (a false marker in garbage) is dropped at once.
    """

    dialect = COLA_B

    def __init__(self, max_frame: int = MAX_FRAME_BYTES) -> None:
        self._buf = bytearray()
        self.max_frame = max_frame
        self.frames = 0
        self.garbage_bytes = 0
        self.bad_checksums = 0
        self.dropped_frames = 0

    def __len__(self) -> int:
        return len(self._buf)

    def clear(self) -> None:
        """Forget buffered bytes."""
        self._buf.clear()

    def _frame_at(self, k: int) -> int | None:
        """Length of the complete valid frame at ``k``, else None."""
        buf = self._buf
        if len(buf) < k + 9:
            return None
        n = int.from_bytes(buf[k + 4:k + 8], "big")
        if not 3 <= n <= self.max_frame or k + 9 + n > len(buf):
            return None
        payload = buf[k + 8:k + 8 + n]
        if not _plausible(payload) or xor_checksum(payload) != buf[k + 8 + n]:
            return None
        return 9 + n

    def _drop(self, n: int) -> None:
        self.garbage_bytes += n
        del self._buf[:n]

    def feed(self, data: bytes | bytearray | memoryview) -> list[bytes]:
        """Append ``data``; return the complete, checked payloads."""
        buf = self._buf
        buf += data
        out: list[bytes] = []
        while True:
            s = buf.find(COLA_B_MARKER)
            if s < 0:
                keep = 0
                while keep < 3 and keep < len(buf) and buf[len(buf) - 1 - keep] == 0x02:
                    keep += 1
                self._drop(len(buf) - keep)
                break
            if s:
                self._drop(s)
            if len(buf) < 8:
                break
            n = int.from_bytes(buf[4:8], "big")
            if not 3 <= n <= self.max_frame:
                self.dropped_frames += 1
                self._drop(1)
                continue
            if len(buf) < 9 + n:
                k = buf.find(COLA_B_MARKER, 1)
                while k >= 0 and self._frame_at(k) is None:
                    k = buf.find(COLA_B_MARKER, k + 1)
                if k < 0:
                    break
                self.dropped_frames += 1
                self._drop(k)
                continue
            payload = bytes(buf[8:8 + n])
            if xor_checksum(payload) != buf[8 + n]:
                self.bad_checksums += 1
                self._drop(1)
                continue
            if not _plausible(payload):
                self.dropped_frames += 1
                self._drop(1)
                continue
            del buf[:9 + n]
            self.frames += 1
            out.append(payload)
        return out


def make_buffer(dialect: str, max_frame: int = MAX_FRAME_BYTES) -> ColaABuffer | ColaBBuffer:
    """The streaming buffer for ``dialect``."""
    d = normalize_dialect(dialect)
    return ColaABuffer(max_frame) if d == COLA_A else ColaBBuffer(max_frame)
