"""The sensor step's compiled kernels against the plain numpy reference on random scenes."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from acslam_gym.coverage import CoverageGrid
from acslam_gym.landmarks import ExtractorParams, LandmarkExtractor
from acslam_gym.lidar import Lidar, LidarParams, LidarScene, beam_directions, raycast
from acslam_gym.maps import MapSpec, box_walls
from acslam_gym.sensor_reference import cast_reference, coverage_reference, extract_reference

SIZE = (4.0, 3.0)


def _scene(rng: np.random.Generator, n_walls: int, n_circles: int):
    """Random walls (inside a box) and circles in a 4 m x 3 m world."""
    walls = np.column_stack([rng.uniform(0, SIZE[0], n_walls), rng.uniform(0, SIZE[1], n_walls),
                             rng.uniform(0, SIZE[0], n_walls), rng.uniform(0, SIZE[1], n_walls)])
    if n_walls and rng.random() < 0.3:  # a degenerate (zero-length) wall
        walls[0, 2:] = walls[0, :2]
    walls = np.concatenate([box_walls(0.0, 0.0, *SIZE), walls])
    circles = np.column_stack([rng.uniform(0, SIZE[0], n_circles),
                               rng.uniform(0, SIZE[1], n_circles),
                               rng.uniform(0.03, 0.25, n_circles)])
    return walls, circles


@given(seed=st.integers(0, 2**32 - 1), n_walls=st.integers(0, 8), n_circles=st.integers(0, 6),
       n_beams=st.integers(1, 64), max_range=st.floats(0.05, 6.0))
def test_cast_kernel_equals_reference(seed, n_walls, n_circles, n_beams, max_range):
    rng = np.random.default_rng(seed)
    walls, circles = _scene(rng, n_walls, n_circles)
    if rng.random() < 0.2:  # no shapes at all: every beam reports max_range
        walls, circles = np.zeros((0, 4)), np.zeros((0, 3))
    origin = rng.uniform([-0.5, -0.5], [SIZE[0] + 0.5, SIZE[1] + 0.5])  # also outside
    if len(circles) and rng.random() < 0.2:
        origin = circles[0, :2] + 0.5 * circles[0, 2]  # inside a circle: every beam hits at 0
    dirs = beam_directions(rng.uniform(-np.pi, np.pi), np.linspace(-np.pi, np.pi, n_beams))
    got = raycast(origin, dirs, max_range, walls, circles)
    want = cast_reference(origin, dirs, max_range, walls, circles)
    np.testing.assert_array_equal(got[1], want[1])
    np.testing.assert_array_equal(got[2], want[2])
    np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-12)


@given(seed=st.integers(0, 2**32 - 1), n_circles=st.integers(0, 10))
def test_scan_of_a_scene_equals_the_generic_cast(seed, n_circles):
    """The bucketed scene tests a superset of the shapes in range: the same scan."""
    rng = np.random.default_rng(seed)
    walls, circles = _scene(rng, 5, n_circles)
    lidar = Lidar(LidarParams.noiseless())
    scene = LidarScene(walls, circles, lidar.params.max_range, cell=float(rng.uniform(0.05, 1)))
    for _ in range(5):
        pose = np.array([*rng.uniform([-0.3, -0.3], [SIZE[0] + 0.3, SIZE[1] + 0.3]),
                         rng.uniform(-4, 4)])
        a = lidar.scan_scene(pose, scene)
        b = cast_reference(pose[:2], beam_directions(pose[2], lidar.angles),
                           lidar.params.max_range, walls, circles)
        for x, y in zip(a, lidar.scan(pose, walls, circles), strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-9)


def test_noisy_scan_draws_one_normal_per_beam_from_the_rng():
    walls, circles = _scene(np.random.default_rng(0), 3, 4)
    noisy = Lidar(LidarParams(range_noise_var=1e-4))
    clean = Lidar(LidarParams.noiseless())
    pose = np.array([2.0, 1.5, 0.3])
    r, _, _ = noisy.scan(pose, walls, circles, np.random.default_rng(5))
    r0, _, _ = clean.scan(pose, walls, circles)
    z = np.random.default_rng(5).standard_normal(r.size)
    hit = r0 < clean.params.max_range
    want = np.where(hit, np.clip(z * 1e-2 + r0, 0.0, noisy.params.max_range), r0)
    np.testing.assert_array_equal(r, want)


@given(seed=st.integers(0, 2**32 - 1), n_circles=st.integers(0, 8),
       known=st.booleans(), holes=st.booleans())
@example(seed=0, n_circles=3, known=False, holes=True)  # a noise-free wall piece between holes
def test_extraction_kernel_equals_reference(seed, n_circles, known, holes):
    rng = np.random.default_rng(seed)
    walls, circles = _scene(rng, 2, n_circles)
    if known:
        circles[:, 2] = 0.1
    params = ExtractorParams(radius=0.1 if known else None)
    lidar = Lidar(LidarParams(range_noise_var=float(rng.choice([0.0, 1e-6, 1e-5]))))
    extractor = LandmarkExtractor(lidar.angles, lidar.params.max_range, params)
    for _ in range(4):
        pose = np.array([*rng.uniform([0.2, 0.2], [SIZE[0] - 0.2, SIZE[1] - 0.2]),
                         rng.uniform(-4, 4)])
        ranges, _, _ = lidar.scan(pose, walls, circles, rng)
        if holes:  # invalid readings (NaN) never join a cluster
            ranges[rng.integers(0, ranges.size, 12)] = np.nan
        got = extractor.extract(ranges)
        want = extract_reference(ranges, lidar.angles, lidar.params.max_range, params)
        assert len(got) == len(want)
        if want:
            w = np.array(want)
            np.testing.assert_array_equal(got.first_beam, w[:, 3])
            np.testing.assert_array_equal(got.last_beam, w[:, 4])
            np.testing.assert_allclose(got.ranges, w[:, 0], rtol=0, atol=1e-9)
            np.testing.assert_allclose(got.bearings, w[:, 1], rtol=0, atol=1e-9)
            np.testing.assert_allclose(got.radii, w[:, 2], rtol=0, atol=1e-9)


def test_a_straight_wall_piece_is_no_landmark_at_any_scale():
    # exactly collinear hits: the circle fit is refused at any distance (an absolute test
    # on the determinant lets the rounding of such a piece through as a small circle)
    lidar = Lidar(LidarParams.noiseless())
    for distance in (0.05, 0.24, 0.9):
        wall = np.array([[distance, -5.0, distance, 5.0]])
        ranges, _, _ = lidar.scan(np.zeros(3), wall, np.zeros((0, 3)))
        ranges[[40, 85]] = np.nan  # a short piece between two invalid readings
        extractor = LandmarkExtractor(lidar.angles, lidar.params.max_range)
        assert len(extractor.extract(ranges)) == 0
        assert extract_reference(ranges, lidar.angles, lidar.params.max_range) == []


def test_extraction_of_an_empty_scan_and_of_a_lone_post():
    lidar = Lidar(LidarParams.noiseless())
    extractor = LandmarkExtractor(lidar.angles, lidar.params.max_range)
    assert len(extractor.extract(np.full(lidar.angles.size, lidar.params.max_range))) == 0
    ranges, _, _ = lidar.scan(np.array([0.0, 0.0, 0.0]), np.zeros((0, 4)),
                              np.array([[0.6, 0.2, 0.1]]))
    (found,) = [extractor.extract(ranges)]
    assert len(found) == 1
    assert abs(found.ranges[0] - np.hypot(0.6, 0.2)) < 1e-9
    assert abs(found.bearings[0] - np.arctan2(0.2, 0.6)) < 1e-9


@given(seed=st.integers(0, 2**32 - 1), resolution=st.sampled_from([0.05, 0.1, 0.13]))
def test_coverage_kernel_equals_reference(seed, resolution):
    rng = np.random.default_rng(seed)
    walls, circles = _scene(rng, 2, 3)
    spec = MapSpec(name="random", size=SIZE, walls=walls, landmarks=circles,
                   start_pose=np.array([0.05, 0.05, 0.0]))
    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    grid = CoverageGrid(spec, angles, 1.1, resolution=resolution)
    ny, nx = grid.shape
    cx, cy = np.meshgrid((np.arange(nx) + 0.5) * resolution, (np.arange(ny) + 0.5) * resolution)
    for _ in range(3):
        pose = np.array([*rng.uniform([-0.6, -0.6], [SIZE[0] + 0.6, SIZE[1] + 0.6]),
                         rng.uniform(-4, 4)])
        ranges = rng.uniform(0.05, 1.3, angles.size)
        ranges[rng.random(angles.size) < 0.2] = 1.1  # no hit
        before = grid.seen.copy()
        new = grid.update(pose, ranges)
        covered = coverage_reference(cx, cy, pose, ranges, angles, 1.1, resolution)
        want = before | (covered & grid.reachable)
        np.testing.assert_array_equal(grid.seen, want)
        assert new == int((want & ~before).sum())
    assert grid.n_seen == int(grid.seen.sum())
