"""CoverageGrid.update_many marks what one update per scan marks."""

from __future__ import annotations

import numpy as np
import pytest

from acslam_gym.coverage import CoverageGrid
from acslam_gym.explore import default_scan_angles
from acslam_gym.maps import MapSpec


@pytest.mark.parametrize("seed", range(4))
def test_update_many_equals_one_update_per_scan(seed):
    rng = np.random.default_rng(seed)
    spec = MapSpec(
        name="box",
        size=(4.0, 3.0),
        walls=np.array([[1.5, 0.5, 1.5, 2.0], [2.5, 1.0, 3.5, 1.0]]),
        landmarks=np.array([[0.8, 2.2, 0.06]]),
        start_pose=np.array([0.5, 0.5, 0.0]),
    )
    angles = default_scan_angles(181)
    a = CoverageGrid(spec, angles, 1.1, resolution=0.1 if seed % 2 else 0.05)
    b = CoverageGrid(spec, angles, 1.1, resolution=0.1 if seed % 2 else 0.05)
    n = 30
    poses = np.column_stack(
        [rng.uniform(-0.5, 4.5, n), rng.uniform(-0.5, 3.5, n), rng.uniform(-4, 4, n)]
    )
    poses[3, 2] = np.nan  # an undefined heading sees nothing
    ranges = rng.uniform(0.05, 1.3, (n, angles.size))
    ranges[:, ::7] = 1.1  # no hit
    seq = sum(a.update(p, r) for p, r in zip(poses, ranges, strict=True))
    batch = b.update_many(poses, ranges)
    assert batch == seq == a.n_seen == b.n_seen
    np.testing.assert_array_equal(a.seen, b.seen)
    assert a.fraction == b.fraction
    # and once more: only cells not seen yet count
    more = rng.uniform(0.05, 1.3, (n, angles.size))
    assert b.update_many(poses[::-1], more) == sum(
        a.update(p, r) for p, r in zip(poses[::-1], more, strict=True)
    )
    np.testing.assert_array_equal(a.seen, b.seen)
