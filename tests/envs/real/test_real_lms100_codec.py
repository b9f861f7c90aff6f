"""SOPAS framing and LMDscandata decoding against the fixtures (values checked by hand)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from acslam_gym.envs.real.errors import DeviceError, ProtocolError
from acslam_gym.envs.real.lms100 import (
    INVALID_RAW_MAX,
    Channel,
    DeviceTime,
    Position,
    ScanEvent,
    decode_scandata,
    encode_scandata,
)
from acslam_gym.envs.real.sopas import (
    ColaABuffer,
    ColaAReader,
    ColaBBuffer,
    Param,
    encode_telegram,
    frame_cola_a,
    frame_cola_b,
    normalize_dialect,
    parse_telegram,
    xor_checksum,
)

# ---------------------------------------------------------------- requests, byte for byte


def test_cola_b_examples_byte_exact():
    # the three examples of PROTOCOLS.md ("checked against the manuals")
    assert encode_telegram("cola-b", "sRN", "LMDscandata") == bytes.fromhex(
        "02020202 0000000F 73524E204C4D447363616E64617461 05")
    assert encode_telegram("cola-b", "sEN", "LMDscandata", [Param("u8", 1)]) == bytes.fromhex(
        "02020202 00000011 73454E204C4D447363616E6461746120 01 33")
    assert encode_telegram("cola-b", "sMN", "SetAccessMode",
                           [Param("u8", 3), Param("u32", 0xF4724744)]) == bytes.fromhex(
        "02020202 00000017 734D4E20536574416363657373 4D6F646520 03F4724744 B3")


def test_cola_a_requests_as_in_the_command_table():
    def a(ctype, name, params=()):
        return encode_telegram("cola-a", ctype, name, params)

    assert a("sMN", "SetAccessMode", [Param("u8", 3, digits=2), Param("u32", 0xF4724744)]) == (
        b"\x02sMN SetAccessMode 03 F4724744\x03")
    assert a("sRN", "LMPscancfg") == b"\x02sRN LMPscancfg\x03"
    assert a("sMN", "mLMPsetscancfg", [Param("u32", 5000), Param("i16", 1, dec=True),
                                       Param("u32", 5000), Param("i32", -450000),
                                       Param("i32", 2250000)]) == (
        b"\x02sMN mLMPsetscancfg 1388 +1 1388 FFF92230 225510\x03")
    cfg = [Param("u8", 1, digits=2), Param("u8", 0, digits=2), Param("u8", 1), Param("u8", 1),
           Param("u8", 0), Param("u8", 0, digits=2), Param("u8", 0, digits=2), Param("u8", 0),
           Param("u8", 0), Param("u8", 0), Param("u8", 0), Param("i16", 1, dec=True)]
    assert a("sWN", "LMDscandatacfg", cfg) == (
        b"\x02sWN LMDscandatacfg 01 00 1 1 0 00 00 0 0 0 0 +1\x03")
    assert a("sEN", "LMDscandata", [Param("u8", 1)]) == b"\x02sEN LMDscandata 1\x03"


def test_cola_a_value_coding():
    r = ColaAReader(b"1388 +1 -5 FFF92230 3F800000 7 Derecha 0 12")
    assert r.u32() == 5000  # unsigned hex
    assert r.i16() == 1  # "+1" is decimal
    assert r.i16() == -5
    assert r.i32() == -450000  # two's complement hex
    assert r.f32() == 1.0
    assert r.string() == "Derecha"  # hex length + characters
    assert r.string() == ""
    assert r.u8() == 0x12
    assert r.at_end
    with pytest.raises(ProtocolError, match="does not fit"):
        ColaAReader(b"100").u8()
    with pytest.raises(ProtocolError, match="bad number"):
        ColaAReader(b"1_0").u16()
    assert Param("i32", -450000).cola_a() == b"FFF92230"
    assert Param("f32", 1.0).cola_a() == b"3F800000"
    assert Param("str", "Derecha").cola_a() == b"7 Derecha"
    assert Param("str", "Derecha").cola_b() == b"\x00\x07Derecha"


def test_param_validation():
    with pytest.raises(ValueError, match="256"):
        Param("u8", 256)
    with pytest.raises(ValueError, match="kind"):
        Param("u64", 1)
    with pytest.raises(ValueError, match="dialect"):
        normalize_dialect("cola-c")


def test_replies_and_sfa():
    tel = parse_telegram(b"sRA LMPscancfg 1388 1 1388 FFF92230 225510", "cola-a")
    r = tel.reader()
    assert (tel.cmd_type, tel.name) == ("sRA", "LMPscancfg")
    # 50 Hz, 1 sector, 0.5 deg, -45 deg, +225 deg
    assert (r.u32(), r.u16(), r.u32(), r.i32(), r.i32()) == (5000, 1, 5000, -450000, 2250000)
    assert parse_telegram(b"sFA 5", "cola-a").error_code() == 5
    assert parse_telegram(b"sFA A", "cola-a").error_code() == 10
    assert parse_telegram(b"sFA\x00\x0d", "cola-b").error_code() == 13
    err = DeviceError.from_sfa(5, "sMN LMCstartmeas")
    assert err.code == 5 and "invalid data" in str(err) and "LMCstartmeas" in str(err)
    tel = parse_telegram(b"sWA LMDscandatacfg", "cola-b")
    assert (tel.cmd_type, tel.name, tel.body) == ("sWA", "LMDscandatacfg", b"")
    with pytest.raises(ProtocolError, match="sXX"):
        parse_telegram(b"hello", "cola-a")


# ---------------------------------------------------------------- fixtures


def test_cola_a_fixture_541_points(cola_a_scan):
    s = decode_scandata(cola_a_scan, "cola-a")
    assert s.command == "sSN" and s.num_points == 541
    assert s.ranges.shape == s.angles.shape == (541,)
    # start angle FFF92230 = -450000 -> -45 deg SICK -> -135 deg robot; step 1388 = 0.5 deg
    assert math.degrees(s.angles[0]) == pytest.approx(-135.0)
    assert math.degrees(s.angles[1]) == pytest.approx(-134.5)
    assert s.angles[270] == pytest.approx(0.0)  # -45 + 270 * 0.5 = 90 deg SICK = straight ahead
    assert math.degrees(s.angles[-1]) == pytest.approx(135.0)
    assert s.angle_increment == pytest.approx(math.radians(0.5))
    # first value "293" = 0x293 = 2*256 + 9*16 + 3 = 659 mm (scale 3F800000 = 1.0, offset 0)
    assert s.ranges[0] == pytest.approx(0.659)
    # value 270 "1D42" = 1*4096 + 13*256 + 4*16 + 2 = 7490 mm straight ahead
    assert s.ranges[270] == pytest.approx(7.490)
    # value 93 is "3" and value 177 is "0": no-echo codes, not distances
    assert np.isnan(s.ranges[93]) and np.isnan(s.ranges[177])
    assert int(np.isnan(s.ranges).sum()) == 63  # raw values <= 15 in the telegram
    assert np.nanmax(s.ranges) == pytest.approx(14.892)  # 3A2C = 14892 mm
    assert s.scan_counter == 0xC1C6 == 49606
    assert s.telegram_counter == 0xC1C3
    assert s.timestamp_us == 0x8B621C37
    assert s.transmission_us == 0x8B627603
    assert s.frequency_hz == 50.0  # 1388 = 5000 (1/100 Hz)
    assert s.measurement_frequency_hz == 36000.0  # 168 = 360 (x100 Hz)
    assert s.serial_number == 0xA037B9 and s.device_status == (0, 0)
    assert s.outputs == (7, 0)
    assert s.rssi is None and s.device_name is None and s.device_time is None
    assert s.optional_blocks_ok


def test_cola_a_fixture_with_name_and_time(cola_a_scan_name_time):
    s = decode_scandata(cola_a_scan_name_time, "cola-a")
    assert s.command == "sRA" and s.num_points == 541
    assert s.ranges[0] == pytest.approx(0.126)  # "7E" = 126 mm
    assert s.ranges[270] == pytest.approx(1.525)  # "5F5" = 5*256 + 15*16 + 5 = 1525 mm
    assert s.ranges[-1] == pytest.approx(0.103)  # "67" = 103 mm
    assert s.device_name == "Derecha"
    # time block 7B2 1 1 0 2A 27 28870: 1970-01-01 00:42:39 + 0x28870 = 166000 us
    assert s.device_time == DeviceTime(1970, 1, 1, 0, 42, 39, 166000)
    assert s.scan_counter == 0x37 and s.telegram_counter == 0x45FF
    assert s.optional_blocks_ok


def test_cola_b_fixture_1141_points(cola_b_frame):
    # framing: marker, u32 length 0x0DD8 = 3544, payload, XOR checksum
    assert cola_b_frame[:4] == b"\x02\x02\x02\x02"
    n = int.from_bytes(cola_b_frame[4:8], "big")
    assert n == 3544 == len(cola_b_frame) - 9
    payload = cola_b_frame[8:-1]
    assert xor_checksum(payload) == cola_b_frame[-1]
    assert ColaBBuffer().feed(cola_b_frame) == [payload]
    s = decode_scandata(payload, "cola-b")
    assert s.num_points == 1141
    # start FFFF3CB0 = -50000 -> -5 deg SICK -> -95 deg robot; step 0x683 = 1667 -> 0.1667 deg
    assert math.degrees(s.angles[0]) == pytest.approx(-95.0)
    assert math.degrees(s.angles[1] - s.angles[0]) == pytest.approx(0.1667)
    assert math.degrees(s.angles[-1]) == pytest.approx(-95.0 + 1140 * 0.1667)  # 95.038 deg
    assert s.ranges[0] == pytest.approx(1.305)  # 05 19 = 0x519 = 1305 mm
    assert s.frequency_hz == 25.0  # 0x9C4 = 2500
    assert s.rssi is not None and s.rssi.shape == (1141,)  # 8-bit RSSI1 channel
    assert s.rssi[0] == 254.0  # 0xFE
    assert s.channel("RSSI1").bits == 8
    assert s.device_status == (1, 0)  # "01 00", not fatal
    # time block (no comment flag in this telegram): 07B2 01 01 03 1F 1E 000E2900
    assert s.device_time == DeviceTime(1970, 1, 1, 3, 31, 30, 0x0E2900)
    assert s.optional_blocks_ok


def test_invalid_threshold():
    vals = np.array([0, 3, INVALID_RAW_MAX, INVALID_RAW_MAX + 1, 500, 65535])
    ch = Channel("DIST1", 1.0, 0.0, -450000, 5000, vals)
    s = decode_scandata(encode_scandata("cola-a", [ch]), "cola-a")
    assert np.isnan(s.ranges[:3]).all()
    assert s.ranges[3:] == pytest.approx([0.016, 0.5, 65.535])
    # scale factor 2 (some firmware): distances = raw * 2
    ch = Channel("DIST1", 2.0, 0.0, -450000, 5000, np.array([3, 1000]))
    s = decode_scandata(encode_scandata("cola-b", [ch]), "cola-b")
    assert np.isnan(s.ranges[0]) and s.ranges[1] == pytest.approx(2.0)


@pytest.mark.parametrize("dialect", ["cola-a", "cola-b"])
def test_scandata_round_trip_all_blocks(dialect):
    n = 11
    chans16 = [Channel("DIST1", 1.0, 0.0, -450000, 5000, np.arange(100, 100 + n)),
               Channel("RSSI1", 1.0, 0.0, -450000, 5000, np.arange(n) * 7)]
    chans8 = [Channel("DIST2", 1.0, 0.0, -450000, 5000, np.arange(n) + 20, 8)]
    kw = dict(encoders=[(123456, 7)], position=Position(1.0, 2.0, 0.5, 0.0, 0.0, 1.5, 1),
              device_name="Derecha con espacio", comment="a comment",
              device_time=DeviceTime(2024, 5, 6, 7, 8, 9, 123456),
              event=ScanEvent("FDIN", 42, 99, -1000), scan_counter=70000,
              telegram_counter=3, timestamp_us=2**32 - 1, frequency_hz=25.0)
    s = decode_scandata(encode_scandata(dialect, chans16, chans8, **kw), dialect)
    assert s.channels == tuple(chans16 + chans8)
    assert s.encoders == ((123456, 7),)
    assert s.position == kw["position"]
    assert s.device_name == "Derecha con espacio" and s.comment == "a comment"
    assert s.device_time == kw["device_time"] and s.event == kw["event"]
    assert s.scan_counter == 70000 & 0xFFFF and s.timestamp_us == 2**32 - 1
    assert s.rssi.tolist() == (np.arange(n) * 7).tolist()
    assert s.ranges2 == pytest.approx((np.arange(n) + 20) / 1000)
    assert s.optional_blocks_ok and s.frequency_hz == 25.0


def test_decode_errors_show_bytes(cola_a_scan):
    with pytest.raises(ProtocolError) as ei:
        decode_scandata(cola_a_scan[:500], "cola-a")
    assert "73 53 4e" in str(ei.value)  # "sSN" in hex
    with pytest.raises(ProtocolError, match="not an LMDscandata"):
        decode_scandata(b"sRA LMPscancfg 1388 1 1388 FFF92230 225510", "cola-a")
    ch = Channel("RSSI1", 1.0, 0.0, 0, 5000, np.arange(3))
    with pytest.raises(ProtocolError, match="DIST1"):
        decode_scandata(encode_scandata("cola-b", [ch]), "cola-b")
    bad = cola_a_scan.replace(b" 293 ", b" 2G3 ", 1)
    with pytest.raises(ProtocolError, match="2G3"):
        decode_scandata(bad, "cola-a")


# ---------------------------------------------------------------- buffers


def test_cola_a_buffer_split_merge_garbage(cola_a_scan):
    f = frame_cola_a(cola_a_scan)
    ans = frame_cola_a(b"sAN Run 1")
    stream = b"junk\x03\x02half-frame-without-etx" + f + b"\x00\xff" + ans + f
    buf = ColaABuffer()
    out = []
    for i in range(0, len(stream), 333):
        out += buf.feed(stream[i:i + 333])
    assert out == [cola_a_scan, b"sAN Run 1", cola_a_scan]
    assert buf.garbage_bytes > 0
    # split at every single position
    for cut in range(1, len(ans)):
        b2 = ColaABuffer()
        assert b2.feed(ans[:cut]) + b2.feed(ans[cut:]) == [b"sAN Run 1"]


def test_cola_a_buffer_is_bounded():
    buf = ColaABuffer(max_frame=4096)
    buf.feed(b"\x02")
    for _ in range(50):  # 50 KB of a frame that never ends
        buf.feed(b"A" * 1000)
        assert len(buf) <= 4096
    assert buf.dropped_frames == 1
    assert buf.feed(b"\x02sAN Run 1\x03") == [b"sAN Run 1"]


def test_cola_b_buffer_bad_checksum_false_marker_and_split(cola_b_frame):
    good = frame_cola_b(b"sEA LMDscandata \x01")
    bad = good[:-1] + bytes([good[-1] ^ 1])
    false_marker = b"\x02\x02\x02\x02\x00\x00\xff\xff"  # claims 65535 bytes
    buf = ColaBBuffer()
    out = buf.feed(bad + false_marker + good)
    assert out == [b"sEA LMDscandata \x01"]  # not held back by the false length
    assert buf.bad_checksums == 1
    out = []
    for b in cola_b_frame:
        out += buf.feed(bytes([b]))
    assert out == [cola_b_frame[8:-1]]
    # merged frames in one read
    assert buf.feed(good + good + cola_b_frame) == [good[8:-1], good[8:-1], cola_b_frame[8:-1]]
