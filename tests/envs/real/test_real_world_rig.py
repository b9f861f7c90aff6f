"""The default emulator world, and a rig where the fake robot and fake laser share it."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from acslam_gym.envs.real.arcos import ArcosClient
from acslam_gym.envs.real.emulators import FakeLMS100, FakePioneer
from acslam_gym.envs.real.lms100 import LMS100Client
from acslam_gym.envs.real.world import LockedWorld, SquareRoomWorld, World, locked


def test_square_room_ray_casting():
    w = SquareRoomWorld(half_size=4.0, pillars=[(2.0, 0.0, 0.5)])
    assert isinstance(w, World)
    r = w.scan(np.array([0.0, np.pi / 2, np.pi, -np.pi / 2, np.pi / 4]))
    # pillar ahead: its near edge at 2.0 - 0.5 = 1.5 m; walls 4 m away; corner 4 sqrt(2)
    assert r == pytest.approx([1.5, 4.0, 4.0, 4.0, 4 * math.sqrt(2)])


def test_square_room_motion_and_stall():
    w = SquareRoomWorld(half_size=2.0, pillars=())
    w.step(0.5, 0.0, 1.0)
    assert w.pose() == pytest.approx((0.5, 0.0, 0.0)) and not w.stalled()
    w.step(0.0, math.pi / 2, 1.0)  # turn left 90 deg
    assert w.pose() == pytest.approx((0.5, 0.0, math.pi / 2))
    w.step(1.0, math.pi / 2, 1.0)  # quarter circle of radius 2/pi
    x, y, th = w.pose()
    assert (x, y, th) == pytest.approx((0.5 - 2 / math.pi, 2 / math.pi, math.pi), abs=1e-9)
    w.step(1.0, 0.0, 5.0)  # towards the wall at x = -2: blocked at the robot radius
    assert w.stalled() and w.pose()[0] >= -2.0 + 0.25
    with pytest.raises(ValueError, match="overlaps"):
        SquareRoomWorld(half_size=2.0, pose=(1.9, 0.0, 0.0))


def test_locked_world_is_shared_per_world():
    w = SquareRoomWorld()
    a, b = locked(w), locked(w)
    assert a is b and isinstance(a, LockedWorld) and locked(a) is a
    errors = []

    def hammer():
        try:
            for _ in range(200):
                a.step(0.1, 0.1, 0.01)
                a.scan(np.linspace(-1, 1, 5))
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=hammer) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    assert not errors


def test_robot_and_laser_share_the_world():
    world = SquareRoomWorld(half_size=4.0, pillars=())
    with FakePioneer(world) as robot, FakeLMS100(world) as laser:
        host, port = laser.address
        with ArcosClient(robot.pty_path, timeout=0.3) as base, \
                LMS100Client(host, port, timeout=1.0) as lms:
            ahead0 = lms.read_scan().ranges[270]
            assert ahead0 == pytest.approx(4.0, abs=0.01)
            base.set_velocity(0.5, 0.0)
            for _ in range(8):
                sip = base.read_sip(timeout=1.0)
            base.set_velocity(0.0, 0.0)
            # wait until the robot reports standing still (under load the emulator may take
            # a few cycles to act on the stop), then one more cycle so the pose is settled
            for _ in range(20):
                sip = base.read_sip(timeout=1.0)
                if not sip.moving and sip.velocity == 0.0:
                    break
            sip = base.read_sip(timeout=1.0)
            scan = lms.read_scan()
            # the laser sees the wall come closer by what odometry says the robot drove
            assert 0.3 < sip.x < 0.7
            assert scan.ranges[270] == pytest.approx(4.0 - world.pose()[0], abs=0.01)
            assert sip.x == pytest.approx(world.pose()[0], abs=0.01)
    assert robot.stopped_after_motion()
