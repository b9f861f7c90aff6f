import numpy as np
import pytest

from acslam_gym.coverage import CoverageGrid
from acslam_gym.maps import get_map
from acslam_gym.robot import OdometryParams, apply_increment, relative_increment
from acslam_gym.world import World, WorldConfig


@pytest.mark.parametrize(
    "start, target",
    [
        ((2.5, 2.5, 0.0), "landmark"),  # drives into the landmark at (3.45, 2.5)
        ((0.9, 0.9, np.pi), "wall"),  # drives into the wall x = 0
        ((2.0, 2.0, -np.pi / 2 + 0.4), "wall"),  # glancing blow on the wall y = 0
    ],
)
def test_full_speed_into_obstacles_never_penetrates(start, target):
    world = World(get_map("case1"), WorldConfig.noiseless())
    world.reset(np.array(start))
    rng = np.random.default_rng(0)
    r = world.config.robot.radius
    worst = np.inf
    for _ in range(300):
        world.step(world.config.robot.v_max, 0.0, rng)
        worst = min(worst, world.clearance(world.pose[:2]) + r)
    # the robot's centre never comes closer than radius - 1 cm to the obstacle
    assert worst >= r - 0.01
    assert world.collisions >= 1 and world.in_contact


def test_noiseless_odometry_is_exact():
    # without contacts the encoders see the whole motion (no lateral slip)
    world = World(
        get_map(
            "empty_room",
        ),
        WorldConfig.noiseless(),
    )
    world.reset(np.array([1.5, 1.5, 0.0]))
    rng = np.random.default_rng(0)
    pose = world.pose
    for k in range(100):
        inc = world.step(0.1, 1.0 * np.sin(k / 10), rng)
        est = apply_increment(pose, inc)
        assert np.allclose(est, world.pose, atol=1e-12)
        pose = world.pose
    true_inc = relative_increment(np.array([1.0, 2.0, 0.5]), np.array([1.3, 2.1, 0.7]))
    assert np.allclose(apply_increment(np.array([1.0, 2.0, 0.5]), true_inc), [1.3, 2.1, 0.7])


def test_odometry_noise_statistics():
    cfg = WorldConfig(
        odometry=OdometryParams(var_dx=1e-5, var_dy=1e-5, var_dtheta=1e-4, wheel_slip=0.0)
    )
    world = World(get_map("empty_room"), cfg)
    world.reset()
    rng = np.random.default_rng(1)
    incs = np.array([world.step(0.0, 0.0, rng) for _ in range(4000)])
    assert np.allclose(incs.var(axis=0), [1e-5, 1e-5, 1e-4], rtol=0.1)


def test_blocked_wheels_slip_into_odometry():
    cfg = WorldConfig(odometry=OdometryParams(0.0, 0.0, 0.0, wheel_slip=0.5))
    world = World(get_map("case1"), cfg)
    world.reset(np.array([0.9, 0.9, np.pi]))
    rng = np.random.default_rng(0)
    for _ in range(60):
        world.step(0.4, 0.0, rng)
    inc = world.step(0.4, 0.0, rng)  # pressed against the wall: half the commanded 4 cm
    assert inc[0] == pytest.approx(0.5 * 0.4 * 0.1, abs=2e-3)


def test_start_pose_validation():
    world = World(get_map("case1"))
    with pytest.raises(ValueError, match="into an obstacle"):
        world.reset(np.array([1.7, 1.7, 0.0]))
    with pytest.raises(ValueError, match="outside"):
        world.reset(np.array([7.0, 1.0, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        world.reset(np.array([np.nan, 1.0, 0.0]))
    with pytest.raises(RuntimeError, match="before reset"):
        World(get_map("case1")).step(0.0, 0.0, np.random.default_rng(0))


def test_coverage_counts_only_reachable_seen_cells():
    spec = get_map("empty_room")
    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    grid = CoverageGrid(spec, angles, max_range=1.1, resolution=0.05)
    assert grid.fraction == 0.0
    new = grid.update(np.array([1.5, 1.5, 0.0]), np.full(181, 1.1))
    half_disc = 0.5 * np.pi * 1.1**2 / 0.05**2
    assert new == pytest.approx(half_disc, rel=0.1)
    assert grid.update(np.array([1.5, 1.5, 0.0]), np.full(181, 1.1)) == 0  # nothing new
    # blocked beams see less
    g2 = CoverageGrid(spec, angles, max_range=1.1, resolution=0.05)
    assert g2.update(np.array([1.5, 1.5, 0.0]), np.full(181, 0.3)) < 0.1 * new
