"""ARCOS packets byte for byte against arcos_test_vectors.json, SIP/SYNC2 parsing, the buffer."""

from __future__ import annotations

import math

import pytest
from acslam_gym.envs.real.arcos import (
    ArcosBuffer,
    ArcosPacket,
    Command,
    PoseUnwrapper,
    checksum,
    decode_command,
    decode_packet,
    encode_command,
    encode_packet,
    encode_sip,
    encode_sync2_reply,
    encode_vel2,
    parse_sip,
    parse_sync2,
)
from acslam_gym.envs.real.errors import ProtocolError

# every documented/computed vector -> how the codec builds it
BUILDERS = {
    "SYNC0": lambda: encode_command(Command.SYNC0),
    "SYNC1": lambda: encode_command(Command.SYNC1),
    "SYNC2": lambda: encode_command(Command.SYNC2),
    "OPEN (no arg)": lambda: encode_command(Command.OPEN),
    "CLOSE (no arg)": lambda: encode_command(Command.CLOSE),
    "PULSE": lambda: encode_command(Command.PULSE),
    "ENABLE 1": lambda: encode_command(Command.ENABLE, 1),
    "OPEN int 1 (as ARIA sends it)": lambda: encode_command(Command.OPEN, 1),
    "CLOSE int 1 (as ARIA sends it)": lambda: encode_command(Command.CLOSE, 1),
    "ENABLE 0": lambda: encode_command(Command.ENABLE, 0),
    "VEL +300 mm/s": lambda: encode_command(Command.VEL, 300),
    "VEL -300 mm/s": lambda: encode_command(Command.VEL, -300),
    "RVEL +45 deg/s": lambda: encode_command(Command.RVEL, 45),
    "RVEL -45 deg/s": lambda: encode_command(Command.RVEL, -45),
    "VEL2 L=+10 R=-10 (x Vel2Divisor 20 -> +-200 mm/s)": lambda: encode_vel2(10, -10),
    "SETV 500": lambda: encode_command(Command.SETV, 500),
    "SETRV 90": lambda: encode_command(Command.SETRV, 90),
    "SETA +300": lambda: encode_command(Command.SETA, 300),
    "SETA -300 (decel)": lambda: encode_command(Command.SETA, -300),
    "SETO": lambda: encode_command(Command.SETO),
    "STOP": lambda: encode_command(Command.STOP),
    "E_STOP": lambda: encode_command(Command.E_STOP),
    "SONAR 0": lambda: encode_command(Command.SONAR, 0),
    "CONFIG 1": lambda: encode_command(Command.CONFIG, 1),
    "HOSTBAUD 4 (115200)": lambda: encode_command(Command.HOSTBAUD, 4),
}


def test_every_command_vector_is_covered(arcos_vectors):
    wanted = {n for n, v in arcos_vectors.items() if v["kind"] in ("documented", "computed")}
    assert wanted == set(BUILDERS)


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_command_vectors_byte_exact(arcos_vectors, name):
    v = arcos_vectors[name]
    assert bytes(v["bytes"]) == bytes.fromhex(v["hex"])
    assert BUILDERS[name]().hex() == v["hex"]
    # and they decode back
    pkt = decode_packet(bytes.fromhex(v["hex"]))
    assert pkt.to_bytes().hex() == v["hex"]


def test_documented_examples_from_protocols_md():
    assert encode_command(Command.PULSE) == bytes([0xFA, 0xFB, 0x03, 0x00, 0x00, 0x00])
    assert encode_command(Command.ENABLE, 1).hex(" ") == "fa fb 06 04 3b 01 00 05 3b"
    # VEL -300: 0x1B + LE(300)=2C 01; checksum 0x0B1B + 0x2C01 = 0x371C
    assert encode_command(Command.VEL, -300).hex(" ") == "fa fb 06 0b 1b 2c 01 37 1c"


def test_checksum_odd_byte_is_xored_into_low_byte():
    # words 0x0B1B + 0x2C01 = 0x371C, then 0x37 ^ ... : the leftover byte 0x05 XOR low byte
    assert checksum(bytes([0x0B, 0x1B, 0x2C, 0x01, 0x05])) == 0x371C ^ 0x05
    assert checksum(b"\x00") == 0x0000
    assert checksum(b"\x02") == 0x0002


def test_decode_command_arguments(arcos_vectors):
    c = decode_command(decode_packet(bytes.fromhex(arcos_vectors["VEL -300 mm/s"]["hex"])))
    assert (c.cmd, c.arg) == (Command.VEL, -300)
    c = decode_command(decode_packet(encode_command(Command.OPEN)))
    assert (c.cmd, c.arg) == (Command.OPEN, None)
    c = decode_command(decode_packet(encode_command(99, "hi")))
    assert (c.cmd, c.arg) == (99, b"hi")


def test_encode_command_rejects_bad_values():
    with pytest.raises(ValueError, match="65536"):
        encode_command(Command.VEL, 65536)
    with pytest.raises(ValueError, match="256"):
        encode_command(256)
    with pytest.raises(ValueError, match="signed byte"):
        encode_vel2(200, 0)
    with pytest.raises(ValueError, match="1.5"):
        encode_command(Command.VEL, 1.5)  # type: ignore[arg-type]


def test_decode_packet_rejects_bad_count_and_checksum(arcos_vectors):
    bad = bytes.fromhex(arcos_vectors[
        "standard SIP with corrupted checksum (synthetic, must be rejected)"]["hex"])
    with pytest.raises(ProtocolError) as ei:
        decode_packet(bad)
    assert "checksum" in str(ei.value) and "fa fb 28 32" in str(ei.value)  # bytes shown in hex
    with pytest.raises(ProtocolError, match="count byte 1"):
        decode_packet(b"\xfa\xfb\x01\x00\x00")
    with pytest.raises(ProtocolError, match="count byte 250"):
        decode_packet(b"\xfa\xfb\xfa" + bytes(253))
    with pytest.raises(ProtocolError):
        decode_packet(b"\xfa\xfb\x03\x00\x00")  # truncated


def test_sync2_reply(arcos_vectors):
    v = bytes.fromhex(arcos_vectors["SYNC2 reply (synthetic)"]["hex"])
    ident = parse_sync2(decode_packet(v))
    assert (ident.name, ident.robot_class, ident.subclass) == ("P3DX_0001", "Pioneer", "p3dx-sh")
    assert encode_sync2_reply("P3DX_0001", "Pioneer", "p3dx-sh") == v
    with pytest.raises(ProtocolError):
        parse_sync2(b"\x02only-one\x00")


def test_standard_sip(arcos_vectors):
    v = bytes.fromhex(arcos_vectors["standard SIP 0x32 (synthetic)"]["hex"])
    s = parse_sip(decode_packet(v))
    assert s.packet_type == 0x32 and not s.moving
    assert s.x == pytest.approx(1.0)  # XPOS 0x03E8 = 1000 mm
    assert s.y == pytest.approx(-0.5)  # YPOS 0x7E0C: 15-bit signed 32268 - 32768 = -500 mm
    assert s.theta == pytest.approx(math.pi / 2)  # 1024 * 2 pi / 4096
    assert s.left_velocity == pytest.approx(0.100)
    assert s.right_velocity == pytest.approx(0.120)
    assert s.battery_v == pytest.approx(12.5)
    assert not s.stalled and not s.estop and s.motors_enabled
    assert s.sonar == {0: pytest.approx(1.5), 7: pytest.approx(5.0)}
    assert s.digin == 0xFF
    assert s.battery_x10 == 125 and s.charge_state == 0 and s.fault_flags == 0
    assert s.rot_velocity == pytest.approx(math.radians(3.2))
    assert s.omega == pytest.approx(math.radians(3.2))
    assert s.control == pytest.approx(math.pi / 2)
    assert s.extra == b""
    # the encoder reproduces the synthetic SIP byte for byte
    again = encode_sip(x_mm=1000, y_mm=-500, theta_units=1024, left_mm_s=100, right_mm_s=120,
                       battery_dv=125, control=1024, flags=1, sonar={0: 1500, 7: 5000},
                       digin=0xFF, moving=False, rot_vel_ddeg_s=32)
    assert again == v


def test_sip_stall_estop(arcos_vectors):
    name = "SIP 0x33 both wheels stalled + E-stop flag (synthetic)"
    s = parse_sip(decode_packet(bytes.fromhex(arcos_vectors[name]["hex"])))
    assert s.moving and s.stalled and s.left_stalled and s.right_stalled
    assert s.estop and s.motors_enabled and not s.estall
    assert s.front_bumpers == 0 and s.rear_bumpers == 0


def test_sip_without_and_with_partial_trailing_fields():
    base = encode_sip(x_mm=10, y_mm=20, theta_units=-2048, left_mm_s=-5, right_mm_s=5,
                      battery_dv=115, trailing=False)
    s = parse_sip(decode_packet(base))
    assert s.battery_x10 is None and s.rot_velocity is None and s.fault_flags is None
    assert s.battery_v == pytest.approx(11.5)  # from the u8 field
    assert s.theta == pytest.approx(math.pi)  # -2048 units = -pi, wrapped to (-pi, pi]
    assert s.battery_low and not s.battery_critical
    # only battery x10 + charge state present: rotvel stays None
    payload = decode_packet(base).payload + (117).to_bytes(2, "little") + b"\x01"
    s = parse_sip(payload)
    assert s.battery_x10 == 117 and s.charge_state == 1 and s.rot_velocity is None
    assert s.battery_v == pytest.approx(11.7)
    assert s.omega == pytest.approx(10 / 2 * 0.0056)  # (R - L) / 2 * 0.0056


def test_sip_truncated_and_wrong_type():
    p = decode_packet(encode_sip(x_mm=0, y_mm=0, theta_units=0, left_mm_s=0,
                                 right_mm_s=0)).payload
    with pytest.raises(ProtocolError, match="truncated"):
        parse_sip(p[:15])
    with pytest.raises(ProtocolError, match="truncated"):
        parse_sip(p[:19] + b"\x09")  # 9 sonar readings announced, none there
    with pytest.raises(ProtocolError, match="0x32"):
        parse_sip(b"\x20" + p[1:])


def test_position_unwrapping_across_0x8000():
    u = PoseUnwrapper()
    # consecutive steps stay below 16.384 m (half the 15-bit range), as between two SIPs
    truth = [16000, 16383, 16500, 20000, 32000, 33000, 40000, 50000, 60000, 45000, 30000,
             15000, 0, -15000, -20000, -35000]
    for mm in truth:
        x, _ = u.update(mm & 0x7FFF, 0)
        assert x == mm
    # the same through SIPs
    u = PoseUnwrapper()
    xs = [parse_sip(decode_packet(encode_sip(x_mm=mm, y_mm=-mm, theta_units=0, left_mm_s=0,
                                             right_mm_s=0)), unwrapper=u).x for mm in truth]
    assert xs == pytest.approx([mm / 1000 for mm in truth])


def test_reset_packet_and_buffer(arcos_vectors):
    reset = encode_packet(b"\xff")
    assert reset.hex(" ") == "fa fb 03 ff 00 ff"
    buf = ArcosBuffer()
    assert [p.type for p in buf.feed(reset)] == [0xFF]


def test_buffer_garbage_then_sip(arcos_vectors):
    v = arcos_vectors["garbage + SIP (synthetic, receiver must resync to FA FB)"]
    sip = bytes.fromhex(arcos_vectors["standard SIP 0x32 (synthetic)"]["hex"])
    buf = ArcosBuffer()
    out = buf.feed(bytes.fromhex(v["hex"]))
    assert [p.to_bytes() for p in out] == [sip]
    assert buf.garbage_bytes == 4


def test_buffer_drops_bad_checksum_and_counts(arcos_vectors):
    bad = bytes.fromhex(arcos_vectors[
        "standard SIP with corrupted checksum (synthetic, must be rejected)"]["hex"])
    good = bytes.fromhex(arcos_vectors["standard SIP 0x32 (synthetic)"]["hex"])
    buf = ArcosBuffer()
    out = buf.feed(bad + good + bad)
    assert [p.to_bytes() for p in out] == [good]
    assert buf.bad_checksums == 2


def test_buffer_rejects_bad_counts_and_resyncs():
    good = encode_command(Command.ENABLE, 1)
    buf = ArcosBuffer()
    out = buf.feed(b"\xfa\xfb\x01" + b"\xfa\xfb\xfa" + good)
    assert [p.to_bytes() for p in out] == [good]
    assert buf.bad_lengths == 2


def test_buffer_split_one_byte_at_a_time(arcos_vectors):
    sip = bytes.fromhex(arcos_vectors["standard SIP 0x32 (synthetic)"]["hex"])
    stream = b"\x00\xfa" + sip + encode_command(Command.PULSE) + sip
    buf = ArcosBuffer()
    out: list[ArcosPacket] = []
    for b in stream:
        out += buf.feed(bytes([b]))
    assert [p.type for p in out] == [0x32, 0x00, 0x32]


def test_buffer_false_header_with_long_count_does_not_stall():
    # a false FA FB with N=249 in garbage must not hold back the packet behind it
    good = encode_command(Command.ENABLE, 1)
    buf = ArcosBuffer()
    out = buf.feed(b"\xfa\xfb\xf9\x01\x02" + good)
    assert [p.to_bytes() for p in out] == [good]
