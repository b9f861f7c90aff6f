import numpy as np
import pytest

from acslam_gym.landmarks import ExtractorParams, extract_landmarks
from acslam_gym.lidar import Lidar, LidarParams
from acslam_gym.maps import MapSpec, box_walls


def _truth(pose, lm):
    d = lm[:2] - pose[:2]
    b = np.arctan2(d[1], d[0]) - pose[2]
    return np.hypot(*d), np.arctan2(np.sin(b), np.cos(b))


@pytest.mark.parametrize("radius_known", [False, True])
def test_extraction_recovers_range_and_bearing_without_noise(radius_known):
    rng = np.random.default_rng(3)
    lidar = Lidar(LidarParams.noiseless())
    params = ExtractorParams(radius=0.06 if radius_known else None)
    n_checked = 0
    for _ in range(200):
        pose = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        rho = rng.uniform(0.35, 0.95)
        phi = pose[2] + rng.uniform(-1.4, 1.4)
        lm = np.array([rho * np.cos(phi), rho * np.sin(phi), 0.06])
        ranges, _, _ = lidar.scan(pose, np.zeros((0, 4)), lm[None])
        obs = extract_landmarks(ranges, lidar.angles, 1.10, params)
        assert len(obs) == 1
        r_true, b_true = _truth(pose, lm)
        assert abs(obs.ranges[0] - r_true) < 0.01
        assert abs(obs.bearings[0] - b_true) < np.deg2rad(0.5)
        n_checked += 1
    assert n_checked == 200


def test_walls_and_corners_are_not_landmarks():
    spec = MapSpec("box", (2.0, 2.0), box_walls(0, 0, 2, 2), np.zeros((0, 3)), (1, 1, 0))
    lidar = Lidar(LidarParams.noiseless(max_range=3.0))
    for pose in ([1.0, 1.0, 0.3], [0.4, 0.4, np.pi / 4], [1.6, 0.5, 2.0]):
        ranges, _, _ = lidar.scan(np.array(pose), spec.walls, spec.landmarks)
        assert len(extract_landmarks(ranges, lidar.angles, 3.0)) == 0


def test_noisy_extraction_and_invalid_readings():
    rng = np.random.default_rng(0)
    lidar = Lidar(LidarParams())
    lm = np.array([[0.7, 0.1, 0.06]])
    pose = np.zeros(3)
    ranges, _, _ = lidar.scan(pose, np.zeros((0, 4)), lm, rng)
    ranges = ranges.copy()
    ranges[:10] = np.nan  # a real LMS100 reports invalid beams as NaN
    obs = extract_landmarks(ranges, lidar.angles, 1.10, ExtractorParams(radius=0.06))
    assert len(obs) == 1
    r_true, b_true = _truth(pose, lm[0])
    assert abs(obs.ranges[0] - r_true) < 0.02 and abs(obs.bearings[0] - b_true) < np.deg2rad(2)


def test_shape_errors():
    with pytest.raises(ValueError, match="same length"):
        extract_landmarks(np.ones(5), np.ones(4), 1.0)
