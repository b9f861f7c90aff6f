"""SimulatorWorld: the emulator world protocol on the pymunk world."""

from __future__ import annotations

import math

import numpy as np
import pytest
from acslam_gym.envs.real.sim_world import SimulatorWorld
from acslam_gym.envs.real.world import World, locked

from acslam_gym.lidar import LidarParams
from acslam_gym.world import World as PymunkWorld
from acslam_gym.world import WorldConfig


def test_implements_the_world_protocol_and_scans_like_the_simulator():
    sim = SimulatorWorld("case1", seed=0)
    assert isinstance(sim, World)
    assert sim.pose() == pytest.approx(sim.spec.start_pose)
    ref = PymunkWorld(sim.spec, WorldConfig(lidar=LidarParams.noiseless()))
    ref.reset()
    truth = ref.sense(np.random.default_rng(0)).scan  # 181 beams, 1.10 m
    r = sim.scan(ref.lidar.angles)
    assert r.shape == truth.shape
    assert np.minimum(r, 1.10) == pytest.approx(truth, abs=1e-9)
    # the LMS100 geometry: 541 beams over 270 deg, 20 m: every beam hits a wall of the room
    lms = sim.scan(np.deg2rad(np.arange(-135.0, 135.25, 0.5)))
    assert lms.shape == (541,) and np.all(np.isfinite(lms)) and lms.max() < 5 * math.sqrt(2)


def test_nothing_within_range_is_inf():
    sim = SimulatorWorld("empty_room", scan_range=1.0)  # 3 m room, robot in the middle
    assert np.all(np.isinf(sim.scan(np.linspace(-np.pi, np.pi, 37))))


def test_walls_stop_the_robot_and_set_stalled():
    sim = SimulatorWorld("empty_room")  # start (1.5, 1.5, 0), wall at x = 3
    for _ in range(50):
        sim.step(1.0, 0.0, 0.021)  # faster than the env's 0.4 m/s: the Pioneer's caps apply
    x, y, th = sim.pose()
    assert x == pytest.approx(1.5 + 50 * 0.021, abs=0.03) and not sim.stalled()
    for _ in range(150):
        sim.step(1.0, 0.0, 0.021)
    x, y, th = sim.pose()
    assert 2.7 < x <= 3.0 - 0.25 + 1e-3 and y == pytest.approx(1.5, abs=1e-6)
    assert sim.stalled()
    for _ in range(50):  # turning in place is not blocked (1 s, after one step of latency)
        sim.step(0.0, math.pi / 2, 0.02)
    assert sim.pose()[2] == pytest.approx(math.pi / 2 * 0.98, abs=1e-6) and not sim.stalled()
    assert sim.world.collisions >= 1


def test_time_is_accumulated_in_fixed_physics_steps():
    sim = SimulatorWorld("empty_room", physics_dt=0.02)
    for _ in range(10):
        sim.step(0.5, 0.0, 0.011)  # 0.11 s -> 5 whole steps, 0.01 s carried over
    assert sim.sim_time == pytest.approx(0.10)
    # a command acts one physics step after it is given (as in the simulator): 4 x 1 cm
    assert sim.pose()[0] == pytest.approx(1.5 + 0.04, abs=1e-6)
    sim.step(0.5, 0.0, 10.0)  # a stalled process: only max_catch_up is simulated
    assert sim.sim_time == pytest.approx(0.10 + 0.5)
    sim.reset()
    assert sim.pose() == pytest.approx((1.5, 1.5, 0.0)) and sim.sim_time == 0.0
    with pytest.raises(ValueError, match="physics_dt"):
        SimulatorWorld("empty_room", physics_dt=0.5)
    with pytest.raises(ValueError, match="finite"):
        sim.step(math.nan, 0.0, 0.1)


def test_shared_lock_makes_it_safe_for_both_emulators():
    sim = SimulatorWorld("small_room", seed=1, start_pose=(1.5, 1.5, 0.5))
    lw = locked(sim)
    assert lw is locked(sim)
    lw.step(0.2, 0.1, 0.1)
    assert lw.pose() == pytest.approx(sim.pose()) and lw.stalled() is False
    assert lw.scan(np.zeros(1)).shape == (1,)
