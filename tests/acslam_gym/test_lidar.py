import numpy as np
import pymunk
import pytest

from acslam_gym.lidar import Lidar, LidarParams, raycast
from acslam_gym.maps import generate, get_map


def _pymunk_space(walls, circles):
    space = pymunk.Space()
    for x0, y0, x1, y1 in walls:
        space.add(pymunk.Segment(space.static_body, (x0, y0), (x1, y1), 0.0))
    for x, y, r in circles:
        space.add(pymunk.Circle(space.static_body, r, offset=(x, y)))
    return space


@pytest.mark.parametrize("seed", range(6))
def test_raycast_agrees_with_pymunk_on_random_worlds(seed):
    rng = np.random.default_rng(seed)
    spec = generate(seed)
    space = _pymunk_space(spec.walls, spec.landmarks)
    max_range = 3.0
    checked = 0
    for _ in range(40):
        origin = rng.uniform([0.1, 0.1], np.array(spec.size) - 0.1)
        if (
            len(spec.landmarks)
            and np.min(np.hypot(*(spec.landmarks[:, :2] - origin).T) - spec.landmarks[:, 2]) < 1e-3
        ):
            continue
        ang = rng.uniform(-np.pi, np.pi, 64)
        dirs = np.column_stack([np.cos(ang), np.sin(ang)])
        ranges, wall_id, lm_id = raycast(origin, dirs, max_range, spec.walls, spec.landmarks)
        for d, r, wi, li in zip(dirs, ranges, wall_id, lm_id, strict=True):
            end = origin + max_range * d
            q = space.segment_query_first(tuple(origin), tuple(end), 0.0, pymunk.ShapeFilter())
            expected = max_range if q is None else q.alpha * max_range
            assert abs(r - expected) < 1e-9
            if q is None:
                assert wi == -1 and li == -1
            else:
                assert (wi >= 0) != (li >= 0)
            checked += 1
    assert checked > 1000


def test_noiseless_scan_is_exact_and_noisy_scan_is_clipped():
    spec = get_map("empty_room")  # 3 m room, robot in the middle facing +x
    pose = np.array([1.5, 1.5, 0.0])
    lidar = Lidar(LidarParams.noiseless(max_range=2.0))
    ranges, _, _ = lidar.scan(pose, spec.walls, spec.landmarks)
    mid = len(ranges) // 2
    assert ranges[mid] == pytest.approx(1.5, abs=1e-12)  # straight ahead to x = 3
    assert ranges[0] == pytest.approx(1.5, abs=1e-12)  # right: to y = 0
    noisy = Lidar(LidarParams(max_range=1.5 + 1e-9, range_noise_var=1e-4))
    r2, _, _ = noisy.scan(pose, spec.walls, spec.landmarks, np.random.default_rng(0))
    assert np.all((r2 >= 0) & (r2 <= 1.5 + 1e-9))


def test_lidar_params_validation():
    with pytest.raises(ValueError, match="n_beams"):
        LidarParams(n_beams=1)
    with pytest.raises(ValueError, match="max_range"):
        LidarParams(max_range=float("nan"))
    with pytest.raises(ValueError, match="rng"):
        Lidar(LidarParams()).scan(np.zeros(3) + 1, np.zeros((0, 4)), np.zeros((0, 3)))
