"""LMS100Client against the fake LMS100: start-up, scans vs. the world, faults, recovery."""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import pytest
from acslam_gym.envs.real.emulators import FakeLMS100, LmsFaults
from acslam_gym.envs.real.errors import ConnectionLost, DeviceError, DeviceNotReady, ScanTimeout
from acslam_gym.envs.real.lms100 import LMS100Client
from acslam_gym.envs.real.world import SquareRoomWorld

DIALECTS = ["cola-a", "cola-b"]


def client(laser: FakeLMS100, **kw) -> LMS100Client:
    kw.setdefault("timeout", 1.0)
    kw.setdefault("backoff_initial", 0.05)
    kw.setdefault("poll_interval", 0.05)
    host, port = laser.address
    return LMS100Client(host, port, dialect=laser.dialect, **kw)


@pytest.mark.parametrize("dialect,freq,count", [("cola-a", 50.0, 541), ("cola-b", 25.0, 1081)])
def test_startup_and_scans_match_the_world(dialect, freq, count):
    world = SquareRoomWorld(half_size=4.0, pillars=())
    with FakeLMS100(world, dialect, frequency_hz=freq) as laser, client(laser) as lms:
        assert lms.scan_config.frequency_hz == freq
        assert lms.states_seen[-1] == (7, "measuring")
        s = lms.read_scan()
        assert s.num_points == count and s.frequency_hz == freq
        assert math.degrees(s.angles[0]) == pytest.approx(-135.0)
        assert math.degrees(s.angles[-1]) == pytest.approx(135.0)
        mid = count // 2
        assert s.angles[mid] == pytest.approx(0.0)
        # robot at the centre of an 8 m room: walls at 4 m ahead, left and right
        assert s.ranges[mid] == pytest.approx(4.0, abs=0.002)
        left = int(np.argmin(np.abs(s.angles - np.pi / 2)))
        assert s.ranges[left] == pytest.approx(4.0, abs=0.002)
        # the last beam (135 deg) looks into the corner: 4 * sqrt(2)
        assert s.ranges[-1] == pytest.approx(4 * math.sqrt(2), abs=0.002)
        counters = [lms.read_scan().scan_counter for _ in range(5)]
        assert counters == sorted(counters) and len(set(counters)) == 5
    req = laser.requests
    assert ("sEN", "LMDscandata") in req and ("sMN", "LMCstopmeas") in req  # shut down
    assert not laser.measuring
    order = [n for _, n in list(req)[:8]]
    assert order == ["SetAccessMode", "LMPscancfg", "LMPoutputRange", "LMDscandatacfg",
                     "LMCstartmeas", "STlms", "Run", "LMDscandata"]


@pytest.mark.parametrize("dialect", DIALECTS)
def test_optional_blocks_on_request(dialect):
    with FakeLMS100(dialect=dialect) as laser:
        with client(laser, remission=True, time_block=True, name_block=True) as lms:
            s = lms.read_scan()
            assert s.rssi is not None and s.rssi.shape == s.ranges.shape
            assert s.device_name == "LMS100_EMU"
            assert s.device_time is not None and s.device_time.year >= 2024
            p = lms.poll_scan()
            assert p.command == "sRA" and p.num_points == 541


def test_not_ready_states_are_waited_for():
    with FakeLMS100(faults=LmsFaults(not_ready_s=0.5)) as laser:
        t0 = time.monotonic()
        with client(laser) as lms:
            assert time.monotonic() - t0 >= 0.45
            names = [n for _, n in lms.states_seen]
            assert names[-1] == "measuring" and "rotating" in names
            assert lms.read_scan().num_points == 541


def test_device_not_ready_reports_states():
    with FakeLMS100(faults=LmsFaults(not_ready_s=30.0)) as laser:
        lms = client(laser, ready_timeout=0.3)
        with pytest.raises(DeviceNotReady, match=r"4 \(rotating\)") as ei:
            lms.__enter__()
        assert ei.value.states[0] == (4, "rotating")
        assert lms._sock is None  # __enter__ cleaned up


def test_login_refused():
    with FakeLMS100() as laser:
        with pytest.raises(DeviceError, match="refused login"):
            client(laser, password=0x12345678).__enter__()


@pytest.mark.parametrize("dialect", DIALECTS)
def test_sfa_error_carries_its_meaning(dialect):
    with FakeLMS100(dialect=dialect, faults=LmsFaults(errors={"LMCstartmeas": 4})) as laser:
        lms = client(laser)
        with pytest.raises(DeviceError, match="local condition failed") as ei:
            lms.__enter__()
        assert ei.value.code == 4 and ei.value.request == "sMN LMCstartmeas"


@pytest.mark.parametrize("dialect", DIALECTS)
def test_stream_survives_link_faults(dialect):
    faults = LmsFaults(split_frames=True, merge_frames=True, garbage_prob=0.5,
                       bad_checksum_prob=0.2, drop_prob=0.1, delay_s=0.02)
    with FakeLMS100(dialect=dialect, faults=faults, seed=1) as laser, \
            client(laser, scan_timeout=1.0) as lms:
        counters = [lms.read_scan().scan_counter for _ in range(20)]
        assert counters == sorted(counters)
        st = lms.stats
        assert st["garbage_bytes"] > 0
        assert st["bad_checksums"] + st["bad_scans"] > 0  # corrupted scans were dropped
        assert lms.reconnects == 0


@pytest.mark.parametrize("dialect", DIALECTS)
def test_duplicates_and_interleaved_answers(dialect):
    faults = LmsFaults(duplicate_answers=True, interleave=True)
    with FakeLMS100(dialect=dialect, faults=faults) as laser, client(laser) as lms:
        assert lms.skipped_answers > 0
        assert lms.read_scan().num_points == 541


@pytest.mark.parametrize("dialect", DIALECTS)
def test_disconnect_mid_stream_recovers(dialect, caplog):
    with FakeLMS100(dialect=dialect, faults=LmsFaults(disconnect_after_scans=5)) as laser:
        with client(laser) as lms, caplog.at_level(logging.WARNING):
            counters = [lms.read_scan().scan_counter for _ in range(12)]
            assert counters == sorted(counters)
            assert lms.reconnects == 1 and laser.connections == 2
            assert "closed the connection" in caplog.text


def test_stalled_stream_recovers_by_reconnecting(caplog):
    with FakeLMS100(faults=LmsFaults(stall_after_scans=4)) as laser:
        with client(laser) as lms, caplog.at_level(logging.WARNING):
            for _ in range(8):
                lms.read_scan()
            assert lms.reconnects == 1
            assert "no LMDscandata" in caplog.text


def test_stall_without_auto_reconnect_raises():
    with FakeLMS100(faults=LmsFaults(stall_after_scans=2)) as laser:
        with client(laser, auto_reconnect=False) as lms:
            with pytest.raises(ScanTimeout, match="no LMDscandata"):
                for _ in range(6):
                    lms.read_scan()


def test_laser_gone_gives_up_after_bounded_attempts(caplog):
    # bounded by count and back-off (what the log says the client did), not by wall time,
    # which a loaded machine stretches
    laser = FakeLMS100().start()
    lms = client(laser, max_reconnects=3, backoff_initial=0.02, backoff_max=0.05).__enter__()
    lms.read_scan()
    laser.stop()
    with caplog.at_level(logging.WARNING, logger="acslam_gym.envs.real.lms100"):
        with pytest.raises(ScanTimeout, match="3 reconnect attempts failed"):
            for _ in range(3):  # scans sent before the stop may still be unread: read on
                lms.read_scan()
    planned = [r.args for r in caplog.records if r.getMessage().startswith("LMS100 ")
               and "reconnect attempt" in r.getMessage() and " in " in r.getMessage()]
    assert [(a[2], a[3]) for a in planned] == [(1, 3), (2, 3), (3, 3)]
    assert [a[4] for a in planned] == [0.02, 0.04, 0.05]  # doubled, capped at backoff_max
    assert lms.reconnects == 0
    lms.close()


def test_short_pause_in_stream_is_not_a_failure():
    with FakeLMS100(faults=LmsFaults(stall_after_scans=3, stall_s=0.15)) as laser:
        with client(laser, scan_timeout=0.5) as lms:
            for _ in range(8):
                lms.read_scan()
            assert lms.reconnects == 0


def test_newest_scan_is_returned():
    with FakeLMS100() as laser, client(laser) as lms:
        a = lms.read_scan()
        received = lms.stats["scans"]
        deadline = time.monotonic() + 5.0
        while lms.stats["scans"] < received + 5 and time.monotonic() < deadline:
            time.sleep(0.01)  # let five more scans arrive unread
        b = lms.read_scan()
        assert b.scan_counter - a.scan_counter >= 5  # the newest, not the next one
        assert lms.scans_skipped >= 4


def test_unreachable_device():
    lms = LMS100Client("127.0.0.1", 1, timeout=0.5, auto_reconnect=False)
    with pytest.raises(ConnectionLost, match="connection refused"):
        lms.connect()
    with pytest.raises(ConnectionLost, match="not connected"):
        lms.read_scan()


def test_context_manager_closes_on_exception():
    with FakeLMS100() as laser:
        with pytest.raises(KeyboardInterrupt), client(laser) as lms:
            lms.read_scan()
            raise KeyboardInterrupt
        assert not lms.connected
        assert ("sMN", "LMCstopmeas") in laser.requests
