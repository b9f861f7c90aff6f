"""Building-scale map families and seeded landmark posts."""

from __future__ import annotations

import numpy as np
import pytest

from acslam_gym.maps import MapError, MapSpec, box_walls
from acslam_gym.maps.buildings import (
    FAMILIES,
    POST_WALL_CLEARANCE,
    add_landmark_posts,
    building_map,
)
from acslam_gym.maps.procedural import _point_segment_distance


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_families_are_seeded_valid_and_within_building_scale(family):
    a, b = building_map(family, 3), building_map(family, 3)
    np.testing.assert_array_equal(a.walls, b.walls)
    np.testing.assert_array_equal(a.landmarks, b.landmarks)
    assert a.meta.get("family")
    assert a.n_landmarks >= 4, "landmark SLAM needs landmarks"
    if family != "turtlebot3_world":
        assert 10.0 <= max(a.size) <= 60.0
        assert not np.array_equal(a.walls, building_map(family, 4).walls) or not np.array_equal(
            a.landmarks, building_map(family, 4).landmarks)
    # the start is free: away from walls and landmarks by more than the robot's radius
    p = np.asarray(a.start_pose[:2])
    assert _point_segment_distance(p[None], a.walls).min() > 0.3
    assert np.min(np.hypot(*(a.landmarks[:, :2] - p).T) - a.landmarks[:, 2]) > 0.3


def test_turtlebot3_world_pillar_gaps_fit_the_pioneer():
    m = building_map("turtlebot3_world", 0)
    c = m.landmarks
    d = np.hypot(c[:, None, 0] - c[None, :, 0], c[:, None, 1] - c[None, :, 1])
    np.fill_diagonal(d, np.inf)
    gap = d.min() - 2 * c[0, 2]
    assert d.min() == pytest.approx(1.1)
    assert gap - 0.5 >= 0.2  # the 0.5 m robot passes with >= 0.1 m each side


def test_office_doors_are_wider_than_the_robot():
    m = building_map("office", 0)
    cy0 = m.size[1] / 2 - m.meta["corridor_width"] / 2
    along = m.walls[(np.abs(m.walls[:, 1] - cy0) < 1e-9) & (np.abs(m.walls[:, 3] - cy0) < 1e-9)]
    xs = np.sort(along[:, [0, 2]], axis=1)
    xs = xs[np.argsort(xs[:, 0])]
    gaps = xs[1:, 0] - xs[:-1, 1]
    assert gaps.size >= 2 and np.all(gaps >= 0.9)


def test_added_posts_are_seeded_clear_of_walls_and_spaced():
    room = MapSpec(name="hall", size=(12.0, 8.0), walls=box_walls(0, 0, 12, 8),
                   landmarks=np.zeros((0, 3)), start_pose=(1.0, 1.0, 0.0))
    a = add_landmark_posts(room, density=0.1, seed=7)
    b = add_landmark_posts(room, density=0.1, seed=7)
    c = add_landmark_posts(room, density=0.1, seed=8)
    np.testing.assert_array_equal(a.landmarks, b.landmarks)
    assert not np.array_equal(a.landmarks, c.landmarks)
    assert 1 <= a.meta["posts_added"] <= round(0.1 * 96)
    assert _point_segment_distance(a.landmarks[:, :2], a.walls).min() >= POST_WALL_CLEARANCE
    d = np.hypot(*(a.landmarks[:, None, :2] - a.landmarks[None, :, :2]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 1.5
    assert np.all(np.hypot(*(a.landmarks[:, :2] - [1.0, 1.0]).T) >= 1.0)
    with pytest.raises(MapError, match="density"):
        add_landmark_posts(room, density=-1.0)
    with pytest.raises(MapError, match="unknown map family"):
        building_map("castle")
