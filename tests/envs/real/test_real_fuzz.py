"""Hypothesis fuzzing: parsers and buffers only ever raise ProtocolError, and a valid frame that
follows garbage (split at arbitrary points) is never lost."""

from __future__ import annotations

import numpy as np
from acslam_gym.envs.real.arcos import (
    MAX_COUNT,
    MIN_COUNT,
    ArcosBuffer,
    ArcosPacket,
    checksum,
    decode_command,
    decode_packet,
    encode_packet,
    parse_sip,
    parse_sync2,
)
from acslam_gym.envs.real.errors import ProtocolError
from acslam_gym.envs.real.lms100 import Channel, decode_scandata, encode_scandata
from acslam_gym.envs.real.sopas import (
    COLA_B_MARKER,
    ColaABuffer,
    ColaBBuffer,
    frame_cola_a,
    frame_cola_b,
    parse_telegram,
    xor_checksum,
)
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

FUZZ = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
DIALECTS = st.sampled_from(["cola-a", "cola-b"])


def only_protocol_errors(fn, *args):
    try:
        fn(*args)
    except ProtocolError:
        pass


def feed_split(buf, stream: bytes, cuts: list[int]) -> list:
    out = []
    prev = 0
    for c in sorted({min(max(c, 0), len(stream)) for c in cuts}) + [len(stream)]:
        out += buf.feed(stream[prev:c])
        prev = c
    return out


def is_subsequence(needles: list, hay: list) -> bool:
    it = iter(hay)
    return all(any(n == h for h in it) for n in needles)


# ------------------------------------------------------------------ parsers


@FUZZ
@given(st.binary(max_size=300))
def test_arcos_parsers_raise_only_protocol_error(data):
    only_protocol_errors(decode_packet, data)
    only_protocol_errors(parse_sip, data)
    only_protocol_errors(parse_sync2, data)
    only_protocol_errors(decode_command, ArcosPacket(data))


@FUZZ
@given(st.binary(min_size=1, max_size=247))
def test_arcos_sip_with_valid_header(body):
    only_protocol_errors(parse_sip, b"\x32" + body)
    only_protocol_errors(parse_sip, decode_packet(encode_packet(b"\x33" + body[:246])))


@FUZZ
@given(st.binary(max_size=600), DIALECTS)
def test_sopas_parsers_raise_only_protocol_error(data, dialect):
    only_protocol_errors(decode_scandata, data, dialect)
    only_protocol_errors(decode_scandata, b"sSN LMDscandata " + data, dialect)
    only_protocol_errors(parse_telegram, data, dialect)


@FUZZ
@given(data=st.data())
def test_mutated_fixtures_raise_only_protocol_error(cola_a_scan, cola_b_frame, data):
    dialect = data.draw(DIALECTS)
    payload = bytearray(cola_a_scan if dialect == "cola-a" else cola_b_frame[8:-1])
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(payload) - 1))
        payload[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(payload)))
    only_protocol_errors(decode_scandata, bytes(payload), dialect)
    only_protocol_errors(decode_scandata, bytes(payload[:cut]), dialect)


@FUZZ
@given(st.data())
def test_cola_a_token_fuzz(data):
    tokens = data.draw(st.lists(st.sampled_from(
        ["0", "1", "FF", "+1", "-1", "FFFFFFFF", "3F800000", "DIST1", "RSSI1", "7", "Derecha",
         "21D", "1388", "", "zz", "+", "-99999999999"]), max_size=60))
    only_protocol_errors(decode_scandata, " ".join(["sSN", "LMDscandata", *tokens]).encode(),
                         "cola-a")


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_scandata_round_trip(data):
    dialect = data.draw(DIALECTS)
    n = data.draw(st.integers(0, 40))
    vals = np.array(data.draw(st.lists(st.integers(0, 65535), min_size=n, max_size=n)),
                    dtype=np.int64)
    start = data.draw(st.integers(-2**31, 2**31 - 1))
    step = data.draw(st.integers(1, 65535))
    chans = [Channel("DIST1", 1.0, 0.0, start, step, vals)]
    name = data.draw(st.none() | st.text("abc XYZ09", max_size=12))
    s = decode_scandata(encode_scandata(dialect, chans, device_name=name), dialect)
    assert s.channels == tuple(chans) and s.device_name == name
    raw_ok = vals > 15
    assert np.array_equal(np.isnan(s.ranges), ~raw_ok)
    np.testing.assert_allclose(s.ranges[raw_ok], vals[raw_ok] / 1000.0)
    assert np.all((s.angles > -np.pi) & (s.angles <= np.pi))


# ------------------------------------------------------------------ buffers

arcos_payloads = st.binary(min_size=1, max_size=MAX_COUNT - 2).filter(
    lambda p: b"\xfa\xfb" not in p)  # frames without an embedded sync header (see below)


def arcos_false_overlap(stream: bytes, garbage_len: int) -> bool:
    """A checksum-valid packet that starts in the garbage and reaches past it.

    Such a packet is indistinguishable from a real one (a 2**-16 coincidence on real links):
    the property under test cannot hold for it, so hypothesis is told to skip it.
    """
    i = stream.find(b"\xfa\xfb")
    while 0 <= i < garbage_len:
        if i + 3 <= len(stream):
            n = stream[i + 2]
            end = i + n + 3
            if MIN_COUNT <= n <= MAX_COUNT and garbage_len < end <= len(stream):
                if checksum(stream[i + 3:end - 2]) == int.from_bytes(stream[end - 2:end], "big"):
                    return True
        i = stream.find(b"\xfa\xfb", i + 1)
    return False


@FUZZ
@given(st.binary(max_size=400), st.lists(st.integers(0, 2000), max_size=12))
def test_arcos_buffer_arbitrary_bytes(data, cuts):
    buf = ArcosBuffer()
    for p in feed_split(buf, data, cuts):
        assert decode_packet(p.to_bytes()) == p  # whatever comes out is a valid packet
    assert len(buf) <= MAX_COUNT + 3


@FUZZ
@given(st.binary(max_size=300), st.lists(arcos_payloads, min_size=1, max_size=4),
       st.lists(st.integers(0, 3000), max_size=10))
def test_arcos_buffer_never_loses_a_frame_after_garbage(garbage, payloads, cuts):
    frames = [encode_packet(p) for p in payloads]
    stream = garbage + b"".join(frames)
    assume(not arcos_false_overlap(stream, len(garbage)))
    out = feed_split(ArcosBuffer(), stream, cuts)
    got = [p.payload for p in out]
    assert got[len(got) - len(payloads):] == payloads


@FUZZ
@given(st.lists(st.tuples(st.binary(max_size=60), arcos_payloads), min_size=1, max_size=5),
       st.lists(st.integers(0, 3000), max_size=10))
def test_arcos_buffer_garbage_between_frames(chunks, cuts):
    stream = b""
    for garbage, payload in chunks:
        assume(not arcos_false_overlap(stream + garbage + encode_packet(payload),
                                       len(stream) + len(garbage)))
        stream += garbage + encode_packet(payload)
    out = feed_split(ArcosBuffer(), stream, cuts)
    assert is_subsequence([p for _, p in chunks], [p.payload for p in out])


sopas_text = st.text(alphabet=st.characters(min_codepoint=0x20, max_codepoint=0x7E),
                     max_size=80)


@FUZZ
@given(st.binary(max_size=300), st.lists(sopas_text, min_size=1, max_size=4),
       st.lists(st.integers(0, 3000), max_size=10))
def test_cola_a_buffer_never_loses_a_frame_after_garbage(garbage, texts, cuts):
    payloads = [b"sRA " + t.encode() for t in texts]
    stream = garbage + b"".join(frame_cola_a(p) for p in payloads)
    out = feed_split(ColaABuffer(), stream, cuts)
    assert out[len(out) - len(payloads):] == payloads


@FUZZ
@given(st.binary(max_size=2000), st.lists(st.integers(0, 3000), max_size=12), DIALECTS)
def test_sopas_buffers_arbitrary_bytes(data, cuts, dialect):
    buf = ColaABuffer() if dialect == "cola-a" else ColaBBuffer()
    for p in feed_split(buf, data, cuts):
        assert p[:1] == b"s"
        only_protocol_errors(parse_telegram, p, dialect)
        only_protocol_errors(decode_scandata, p, dialect)


def cola_b_false_overlap(stream: bytes, garbage_len: int) -> bool:
    """A complete frame with a valid XOR and an ``sXX`` payload starting inside the garbage
    and reaching past it (the 8-bit checksum makes this a 1/256 coincidence per false
    marker with a plausible header)."""
    i = stream.find(COLA_B_MARKER)
    while 0 <= i < garbage_len:
        if i + 8 <= len(stream):
            n = int.from_bytes(stream[i + 4:i + 8], "big")
            end = i + 9 + n
            if 3 <= n and garbage_len < end <= len(stream):
                p = stream[i + 8:i + 8 + n]
                if p[:1] == b"s" and p[1:3].isalpha() and p[1:3].isupper() and (
                        xor_checksum(p) == stream[end - 1]):
                    return True
        i = stream.find(COLA_B_MARKER, i + 1)
    return False


@FUZZ
@given(st.binary(max_size=300), st.lists(st.binary(max_size=200), min_size=1, max_size=4),
       st.lists(st.integers(0, 3000), max_size=10))
def test_cola_b_buffer_never_loses_a_frame_after_garbage(garbage, bodies, cuts):
    payloads = [b"sSN LMDscandata " + b for b in bodies]
    stream = garbage + b"".join(frame_cola_b(p) for p in payloads)
    assume(not cola_b_false_overlap(stream, len(garbage)))
    out = feed_split(ColaBBuffer(), stream, cuts)
    assert out[len(out) - len(payloads):] == payloads


@FUZZ
@given(garbage=st.binary(max_size=200), cuts=st.lists(st.integers(0, 3000), max_size=10))
def test_garbage_then_fixture_frames(cola_a_scan, cola_b_frame, garbage, cuts):
    a = feed_split(ColaABuffer(), garbage + frame_cola_a(cola_a_scan), cuts)
    assert a[-1:] == [cola_a_scan]
    stream = garbage + cola_b_frame
    assume(not cola_b_false_overlap(stream, len(garbage)))
    b = feed_split(ColaBBuffer(), stream, cuts)
    assert b[-1:] == [cola_b_frame[8:-1]]
    decode_scandata(a[-1], "cola-a")
    decode_scandata(b[-1], "cola-b")
