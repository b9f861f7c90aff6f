"""ArcosClient against the fake Pioneer (TCP and pty): handshake, motion, faults, exit paths."""

from __future__ import annotations

import logging
import math
import socket
import time

import pytest
from acslam_gym.envs.real.arcos import ArcosBuffer, ArcosClient, Command, encode_command
from acslam_gym.envs.real.emulators import ArcosFaults, FakePioneer
from acslam_gym.envs.real.errors import ConnectionLost, HandshakeError, ReadTimeout
from acslam_gym.envs.real.world import SquareRoomWorld


def client(url: str, **kw) -> ArcosClient:
    kw.setdefault("timeout", 0.3)
    return ArcosClient(url, **kw)


@pytest.fixture(params=["tcp", "pty"])
def robot(request):
    with FakePioneer(SquareRoomWorld(pillars=())) as r:
        r.test_url = r.url if request.param == "tcp" else r.pty_path
        yield r


def test_connect_drive_and_close(robot):
    with client(robot.test_url) as c:
        assert c.identity.robot_class == "Pioneer" and c.identity.subclass == "p3dx-sh"
        assert c.connected
        sent = c.set_velocity(0.4, 0.0)
        assert sent == (0.4, 0.0)
        t0 = time.monotonic()
        s = c.read_sip(timeout=1.0)
        while time.monotonic() - t0 < 0.6:
            s = c.read_sip(timeout=1.0)
        assert s.motors_enabled and s.moving
        assert s.left_velocity == pytest.approx(0.4) and s.right_velocity == pytest.approx(0.4)
        assert 0.1 < s.x < 0.5 and s.y == pytest.approx(0.0, abs=1e-3)
        # odometry follows the world (the world pose is the truth; odometry started at OPEN)
        wx, wy, _ = robot.world.pose()
        assert abs(wx - s.x) < 0.1
        assert s.sonar and all(0.0 < r <= 5.0 for r in s.sonar.values())
    assert robot.stopped_after_motion()
    assert not robot.motors_enabled
    assert robot.commands(Command.CLOSE)


def test_rotation_sign_and_units(robot):
    with client(robot.test_url) as c:
        v, w = c.set_velocity(0.0, math.radians(45))
        assert w == pytest.approx(math.radians(45))
        time.sleep(0.1)
        assert robot.commands(Command.RVEL)[-1].arg == 45  # deg/s on the wire
        for _ in range(6):
            s = c.read_sip(timeout=1.0)
        assert s.omega == pytest.approx(math.radians(45), abs=0.01)
        assert s.right_velocity > 0 > s.left_velocity  # (R - L) / 2 * 0.0056 = omega
        assert 0.05 < s.theta < 1.2  # 45 deg/s for ~0.6-0.8 s
        c.set_velocity(-0.3, 0.0)
        time.sleep(0.25)
        assert robot.commands(Command.VEL)[-1].arg == -300


@pytest.mark.parametrize("how", ["normal", "exception", "keyboard_interrupt"])
def test_stop_on_every_exit_path(how):
    with FakePioneer(SquareRoomWorld(pillars=()), pty=False) as robot:
        exc = {"normal": None, "exception": RuntimeError("boom"),
               "keyboard_interrupt": KeyboardInterrupt()}[how]
        try:
            with client(robot.url) as c:
                c.set_velocity(0.5, 0.3)
                c.read_sip(timeout=1.0)
                if exc is not None:
                    raise exc
        except (RuntimeError, KeyboardInterrupt) as e:
            assert e is exc
        time.sleep(0.05)
        assert robot.stopped_after_motion(), robot.commands()[-6:]
        assert robot.commands(Command.STOP) and robot.commands(Command.ENABLE)[-1].arg == 0
        assert robot.actual_velocity == (0.0, 0.0)


def test_explicit_stop_disables_motors(robot):
    with client(robot.test_url) as c:
        c.set_velocity(0.2, 0.0)
        c.stop()
        time.sleep(0.3)
        s = c.read_sip(timeout=1.0)
        assert not s.motors_enabled and s.velocity == 0.0
        assert robot.stopped_after_motion()


def test_set_velocity_validation_and_caps():
    with FakePioneer(pty=False) as robot, client(robot.url) as c:
        for bad in (float("nan"), float("inf"), -float("inf")):
            with pytest.raises(ValueError, match="finite"):
                c.set_velocity(bad, 0.0)
            with pytest.raises(ValueError, match="finite"):
                c.set_velocity(0.0, bad)
        assert not robot.commands(Command.VEL)  # nothing was sent
        v, w = c.set_velocity(5.0, -20.0)
        assert (v, w) == (2.2, pytest.approx(-math.radians(500)))
        time.sleep(0.1)
        assert robot.commands(Command.VEL)[-1].arg == 2200
        assert robot.commands(Command.RVEL)[-1].arg == -500


def test_not_connected():
    c = ArcosClient("socket://127.0.0.1:1")
    with pytest.raises(ConnectionLost, match="not connected"):
        c.set_velocity(0.0, 0.0)
    with pytest.raises(ConnectionLost, match="connection refused"):
        c.connect()
    c.close()  # harmless


def test_open_session_is_closed_and_resynced():
    with FakePioneer(pty=False, faults=ArcosFaults(session_open=True)) as robot:
        with client(robot.url) as c:
            c.read_sip(timeout=1.0)
        cmds = [x.cmd for x in robot.commands()]
        # SYNC0 (taken as PULSE by the open session), CLOSE, then a full SYNC0/1/2 + OPEN
        assert cmds[:2] == [Command.SYNC0, Command.CLOSE]
        assert cmds[2:6] == [Command.SYNC0, Command.SYNC1, Command.SYNC2, Command.OPEN]
        assert robot.sessions == 2


def test_missing_echoes_are_retried():
    with FakePioneer(pty=False, faults=ArcosFaults(ignore_syncs=3)) as robot:
        with client(robot.url, timeout=0.15, sync_attempts=6) as c:
            assert c.read_sip(timeout=1.0).seq == 1
        assert len(robot.commands(Command.SYNC0)) >= 4  # three unanswered + the good one


def test_silent_robot_fails_handshake():
    with FakePioneer(pty=False, faults=ArcosFaults(ignore_syncs=10**6)) as robot:
        t0 = time.monotonic()
        with pytest.raises(HandshakeError, match="SYNC0 after 2 attempts"):
            client(robot.url, timeout=0.1, sync_attempts=2).connect()
        assert time.monotonic() - t0 < 2.0


def test_sip_stream_survives_link_faults():
    faults = ArcosFaults(split_packets=True, merge_packets=True, garbage_prob=0.5,
                         bad_checksum_prob=0.2, drop_prob=0.1, delay_s=0.03)
    with FakePioneer(pty=False, faults=faults, seed=3) as robot, client(robot.url) as c:
        c.set_velocity(0.1, 0.0)
        seqs = [c.read_sip(timeout=1.5).seq for _ in range(15)]
        assert seqs == sorted(seqs)
        st = c.stats
        assert st["garbage_bytes"] > 0 and st["bad_checksums"] > 0
    assert robot.stopped_after_motion()


def test_disconnect_mid_stream_raises_connection_lost():
    with FakePioneer(pty=False, faults=ArcosFaults(disconnect_after_sips=3)) as robot:
        c = client(robot.url).connect()
        with pytest.raises(ConnectionLost, match="failed"):
            for _ in range(20):
                c.read_sip(timeout=2.0)
        c.close()  # never raises, even with the link gone


def test_sip_silence_raises_connection_lost():
    with FakePioneer(pty=False, faults=ArcosFaults(stop_sips_after=3)) as robot:
        with client(robot.url, sip_silence_timeout=0.5) as c:
            t0 = time.monotonic()
            with pytest.raises(ConnectionLost, match="no SIP"):
                for _ in range(20):
                    c.read_sip()
            assert time.monotonic() - t0 < 2.0
            assert not c.connected


def test_microcontroller_reset_resyncs_and_keeps_odometry():
    with FakePioneer(pty=False, faults=ArcosFaults(reset_after_sips=6)) as robot:
        with client(robot.url) as c:
            c.set_velocity(0.5, 0.0)
            before = None
            for _ in range(30):
                s = c.read_sip(timeout=1.5)
                if c.resets:
                    break
                before = s
            assert c.resets == 1
            c.set_velocity(0.5, 0.0)  # the reset stopped the robot
            after = c.read_sip(timeout=1.5)
            assert after.x >= before.x - 0.05  # odometry continues from the last pose
            assert robot.sessions == 2
        assert robot.stopped_after_motion()


def test_robot_watchdog_stops_a_silent_client():
    with FakePioneer(pty=False, watchdog_s=0.4) as robot:
        sock = socket.create_connection(("127.0.0.1", robot.port), timeout=1.0)
        buf = ArcosBuffer()
        for step in (0, 1, 2):
            sock.sendall(encode_command(step))
            got = []
            while not got:
                got = [p for p in buf.feed(sock.recv(256)) if p.type == step]
        sock.sendall(encode_command(Command.OPEN) + encode_command(Command.ENABLE, 1)
                     + encode_command(Command.VEL, 300))
        time.sleep(0.2)
        assert robot.actual_velocity[0] == pytest.approx(0.3)
        time.sleep(0.5)  # nothing sent for > 0.4 s
        assert robot.actual_velocity == (0.0, 0.0) and robot.watchdog_trips == 1
        sock.close()


def test_keepalive_feeds_the_watchdog():
    with FakePioneer(pty=False, watchdog_s=0.5) as robot:
        with client(robot.url, command_timeout=None, keepalive_interval=0.2) as c:
            c.set_velocity(0.2, 0.0)
            time.sleep(1.2)
            assert robot.watchdog_trips == 0
            assert robot.actual_velocity[0] == pytest.approx(0.2)
            assert len(robot.commands(Command.PULSE)) >= 3


def test_command_timeout_stops_the_robot(caplog):
    with FakePioneer(pty=False) as robot:
        with client(robot.url, command_timeout=0.3) as c, caplog.at_level(logging.WARNING):
            c.set_velocity(0.3, 0.1)
            time.sleep(0.7)
            assert robot.actual_velocity == (0.0, 0.0)
            assert robot.watchdog_trips == 0
            assert "no velocity command" in caplog.text


def test_battery_warning_and_stall(caplog):
    world = SquareRoomWorld(half_size=1.0, pose=(0.5, 0.0, 0.0), pillars=())
    with FakePioneer(world, pty=False, battery_v=11.4) as robot:
        with caplog.at_level(logging.WARNING), client(robot.url) as c:
            c.set_velocity(0.5, 0.0)  # the wall is 0.25 m away
            for _ in range(10):
                s = c.read_sip(timeout=1.0)
            assert s.stalled and s.left_stalled and s.right_stalled
            assert s.battery_low and s.battery_v == pytest.approx(11.4)
        assert "battery low" in caplog.text


def test_read_sip_timeout():
    with FakePioneer(pty=False, sip_interval=0.3) as robot, client(robot.url) as c:
        c.read_sip(timeout=1.0)
        with pytest.raises(ReadTimeout, match="within 0.02 s"):
            c.read_sip(timeout=0.02)
        assert c.connected
