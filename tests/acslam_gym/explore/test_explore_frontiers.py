"""Section 4: frontier creation (Fig. 5), deletion (Fig. 7), merging, give-up, ordering."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acslam_gym.explore import (
    ExploreParams,
    FrontierMap,
    covered_mask,
    create_frontiers,
    default_scan_angles,
    hit_points,
)

R = 1.10
P = ExploreParams.paper(max_range=R)
ANGLES = default_scan_angles(181)  # 1-degree beams, -90..+90 degrees
FREE = np.full(181, R)


def _expected(pose, robot_angles_deg):
    x, y, th = pose
    a = th + np.deg2rad(robot_angles_deg)
    return np.column_stack([x + R * np.cos(a), y + R * np.sin(a)])


def _blocked(deg_center: float, half_width_deg: float = 3.0, dist: float = 0.5) -> np.ndarray:
    """The free scan with the beams within half_width of deg_center hitting at dist."""
    r = FREE.copy()
    r[np.abs(np.rad2deg(ANGLES) - deg_center) <= half_width_deg] = dist
    return r


def _same_set(a, b, atol=1e-9):
    a = np.asarray(a)
    b = np.asarray(b)
    assert a.shape == b.shape, (a, b)
    d = np.hypot(*(a[:, None, :] - b[None, :, :]).transpose(2, 0, 1))
    assert np.all(d.min(axis=1) <= atol) and np.all(d.min(axis=0) <= atol), (a, b)


# ---------------------------------------------------------------------- creation (Fig. 5)
def test_five_frontiers_when_nothing_blocks():
    pose = np.zeros(3)
    f = create_frontiers(pose, FREE, ANGLES, R, P)
    assert f.shape == (5, 2)
    np.testing.assert_allclose(f, _expected(pose, [-90, -45, 0, 45, 90]), atol=1e-12)


def test_four_frontiers_when_one_beam_hits():
    pose = np.zeros(3)
    f = create_frontiers(pose, _blocked(0.0), ANGLES, R, P)
    assert f.shape == (4, 2)
    np.testing.assert_allclose(f, _expected(pose, [-90, -45, 45, 90]), atol=1e-12)
    f = create_frontiers(pose, _blocked(45.0), ANGLES, R, P)
    np.testing.assert_allclose(f, _expected(pose, [-90, -45, 0, 90]), atol=1e-12)


def test_frontiers_use_the_estimated_pose_with_heading():
    pose = np.array([1.5, -0.7, 2.3])
    f = create_frontiers(pose, _blocked(-90.0), ANGLES, R, P)
    np.testing.assert_allclose(f, _expected(pose, [-45, 0, 45, 90]), atol=1e-12)
    # the one straight ahead lies along the heading
    ahead = pose[:2] + R * np.array([math.cos(2.3), math.sin(2.3)])
    assert np.min(np.hypot(*(f - ahead).T)) < 1e-12


def test_max_range_tolerance():
    r = FREE.copy()
    r[90] = R - 0.5 * P.max_range_tol  # counts as "reaches max range"
    assert create_frontiers(np.zeros(3), r, ANGLES, R, P).shape == (5, 2)
    r[90] = R - 2 * P.max_range_tol  # a hit
    assert create_frontiers(np.zeros(3), r, ANGLES, R, P).shape == (4, 2)


def test_frontier_needs_a_beam_near_the_frontier_angle():
    angles = np.deg2rad(np.arange(-90, 91, 30))  # -90, -60, ..., 90: no beam at +-45
    f = create_frontiers(np.zeros(3), np.full(7, R), angles, R, P)
    np.testing.assert_allclose(f, _expected(np.zeros(3), [-90, 0, 90]), atol=1e-12)


def test_ranges_above_max_are_clipped_and_inf_is_no_return():
    r = FREE.copy()
    r[0] = np.inf
    r[1] = 5.0
    f = create_frontiers(np.zeros(3), r, ANGLES, R, P)
    np.testing.assert_allclose(f, _expected(np.zeros(3), [-90, -45, 0, 45, 90]), atol=1e-12)


def test_hit_points():
    r = _blocked(10.0, half_width_deg=1e-6, dist=0.5)
    h = hit_points([1.0, 1.0, 0.0], r, ANGLES, R, P.max_range_tol)
    a = math.radians(10.0)
    np.testing.assert_allclose(h, [[1.0 + 0.5 * math.cos(a), 1.0 + 0.5 * math.sin(a)]])


# ---------------------------------------------------------------------- coverage (Fig. 7)
def test_covered_mask():
    pose = np.array([0.0, 0.0, 0.0])
    pts = np.array(
        [
            [0.5, 0.0],  # ahead, well inside: covered
            [R - 0.5 * P.coverage_margin, 0.0],  # inside the margin: not covered
            [-0.5, 0.0],  # behind, outside the FOV
            [0.0, 0.5],  # at +90 degrees, the FOV edge: covered
            [0.3, 0.3],  # 45 degrees, but that beam hits at 0.2 m
        ]
    )
    r = _blocked(45.0, half_width_deg=2.0, dist=0.2)
    np.testing.assert_array_equal(
        covered_mask(pts, pose, r, ANGLES, R, P.coverage_margin),
        [True, False, False, True, False],
    )


def test_covered_mask_full_circle_scan_wraps():
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    pts = np.array([[-0.5, 0.001], [-0.5, -0.001], [0.5, 0.0]])
    m = covered_mask(pts, [0.0, 0.0, 0.0], np.full(360, R), angles, R, 0.05)
    np.testing.assert_array_equal(m, [True, True, True])


# ---------------------------------------------------------------------- FrontierMap updates
def test_initial_update_then_only_after_a_step_length():
    fm = FrontierMap(P)
    assert fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R) is True
    assert len(fm) == 5 and fm.n_updates == 1
    np.testing.assert_allclose(fm.current, _expected(np.zeros(3), [-90, -45, 0, 45, 90]))
    assert fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R) is False
    assert fm.update([0.9 * P.step_length, 0.0, 0.0], FREE, ANGLES, R) is False
    assert fm.update([0.9 * P.step_length, 0.0, 0.0], FREE, ANGLES, R, force=True) is True
    assert fm.update([0.9 * P.step_length, P.step_length, 0.0], FREE, ANGLES, R) is True


def test_turning_on_the_spot_triggers_an_update_unless_disabled():
    fm = FrontierMap(P)
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    assert fm.update([0.0, 0.0, 0.5 * P.update_angle], FREE, ANGLES, R) is False
    assert fm.update([0.0, 0.0, 1.1 * P.update_angle], FREE, ANGLES, R) is True
    fm = FrontierMap(dataclasses.replace(P, update_angle=math.inf))
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    assert fm.update([0.0, 0.0, math.pi], FREE, ANGLES, R) is False


def test_covered_frontiers_are_deleted_after_a_step_and_curr_merged():
    """Fig. 6-7: move one step forward in free space."""
    fm = FrontierMap(P)
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    first = fm.frontiers
    step = P.step_length
    assert fm.update([step, 0.0, 0.0], FREE, ANGLES, R)
    # the 0 and +-45 degree frontiers of the first scan are inside the new half-disc
    # (Fig. 7's hollow circles), the +-90 degree ones are behind its edge and kept
    kept = first[[0, 4]]
    new = _expected(np.array([step, 0.0, 0.0]), [-90, -45, 0, 45, 90])
    _same_set(fm.frontiers, np.vstack([kept, new]))
    ages = dict(zip(map(tuple, fm.frontiers.round(9)), fm.ages, strict=True))
    assert ages[tuple(kept[0].round(9))] == 1
    assert ages[tuple(new[2].round(9))] == 0


def test_a_frontier_behind_an_obstacle_is_not_deleted():
    fm = FrontierMap(P)
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    step = P.step_length
    # the beam towards the old frontier ahead (now 0.55 m away) hits at 0.3 m
    fm.update([step, 0.0, 0.0], _blocked(0.0, dist=0.3), ANGLES, R)
    assert np.min(np.hypot(*(fm.frontiers - [R, 0.0]).T)) < 1e-9


def test_merging_near_duplicates():
    fm = FrontierMap(P)
    near = [R + 0.5 * P.merge_distance, 0.0]  # just beyond the range: not covered
    assert fm.add(near) == 1
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    # the new frontier ahead merged into the kept one, which keeps its age
    assert len(fm) == 5
    i = int(np.argmin(np.hypot(*(fm.frontiers - near).T)))
    np.testing.assert_allclose(fm.frontiers[i], near)
    assert fm.ages[i] == 1
    # farther than the merge distance: both stay
    fm2 = FrontierMap(P)
    fm2.add([R + 1.5 * P.merge_distance, 0.0])
    fm2.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    assert len(fm2) == 6
    # add() also drops duplicates among the points given
    fm3 = FrontierMap(P)
    assert fm3.add([[3.0, 3.0], [3.0, 3.0 + 0.5 * P.merge_distance], [5.0, 5.0]]) == 2


def test_known_area_suppresses_frontiers_in_explored_space():
    p_off = dataclasses.replace(P, remember_scans=False)
    for params, expect_inside in [(P, False), (p_off, True)]:
        fm = FrontierMap(params)
        fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
        # turned around, 1.2 m further: its frontier ahead is at (0.1, 0), which the
        # first scan already covered
        fm.update([1.2, 0.0, math.pi], FREE, ANGLES, R)
        inside = bool(np.hypot(*(fm.frontiers - [0.1, 0.0]).T).min() < 1e-9)
        assert inside is expect_inside
    assert fm.n_remembered_scans == 0  # the last map ran with remember_scans=False
    fm = FrontierMap(P)
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    np.testing.assert_array_equal(fm.is_known([[0.5, 0.0], [-0.5, 0.0]]), [True, False])


def test_frontier_clearance_drops_frontiers_next_to_a_hit():
    r = FREE.copy()
    r[np.rad2deg(ANGLES) > 4.0 - 1e-9] = 1.05  # a wall just beside the beam at +5 deg
    r[np.abs(np.rad2deg(ANGLES)) < 1e-9] = R
    fm = FrontierMap(P)
    fm.update([0.0, 0.0, 0.0], r, ANGLES, R)
    assert len(fm) == 2  # only -90 and -45; the 0 deg frontier sits next to the wall
    fm = FrontierMap(dataclasses.replace(P, frontier_clearance=0.0))
    fm.update([0.0, 0.0, 0.0], r, ANGLES, R)
    assert len(fm) == 3


# ---------------------------------------------------------------------- give up, remove
def test_give_up_blacklists_so_it_is_not_recreated():
    fm = FrontierMap(P)
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    ahead = np.array([R, 0.0])
    i = int(np.argmin(np.hypot(*(fm.frontiers - ahead).T)))
    point = fm.give_up(i)
    np.testing.assert_allclose(point, ahead)
    assert len(fm) == 4
    np.testing.assert_allclose(fm.blacklist, [ahead])
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R, force=True)  # the same scan again
    assert len(fm) == 4
    assert np.hypot(*(fm.frontiers - ahead).T).min() > P.blacklist_radius
    # the blacklist radius: inside it nothing is created, outside it is
    assert fm.add(ahead + [0.9 * P.blacklist_radius, 0.0]) == 0
    assert fm.add(ahead + [1.1 * P.blacklist_radius, 0.0]) == 1


def test_give_up_by_point_and_neighbours():
    fm = FrontierMap(P)
    fm.add([[1.0, 1.0], [1.0, 1.0 + 0.8 * P.blacklist_radius], [3.0, 3.0]])
    point = fm.give_up(np.array([1.0, 1.0 + 0.5 * P.merge_distance]))
    np.testing.assert_allclose(point, [1.0, 1.0])
    # the neighbour within the blacklist radius went with it
    np.testing.assert_allclose(fm.frontiers, [[3.0, 3.0]])
    # a point far from every frontier is blacklisted as it is
    np.testing.assert_allclose(fm.give_up([7.0, 7.0]), [7.0, 7.0])
    assert len(fm) == 1 and fm.blacklist.shape == (2, 2)
    with pytest.raises(ValueError, match="index"):
        fm.give_up(5)


def test_remove_and_remove_within_do_not_blacklist():
    fm = FrontierMap(P)
    fm.add([[1.0, 0.0], [2.0, 0.0], [2.1, 0.5]])
    np.testing.assert_allclose(fm.remove(0), [1.0, 0.0])
    assert fm.remove([9.0, 9.0]) is None
    removed = fm.remove_within([2.0, 0.2], 0.35)
    assert removed.shape == (2, 2) and len(fm) == 0
    assert fm.blacklist.shape == (0, 2)
    assert fm.add([1.0, 0.0]) == 1


def test_reset_forgets_everything():
    fm = FrontierMap(P)
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    fm.give_up(0)
    fm.reset()
    assert len(fm) == 0 and fm.blacklist.shape == (0, 2) and fm.n_updates == 0
    assert fm.last_update_pose is None and fm.n_remembered_scans == 0
    assert fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R) and len(fm) == 5


# ---------------------------------------------------------------------- goal selection
def test_nearest_and_ordering():
    fm = FrontierMap(P)
    assert fm.nearest([0.0, 0.0, 0.0]) is None
    fm.update([0.0, 0.0, 0.0], FREE, ANGLES, R)
    # all five at max range: straight ahead first, then +-45, then +-90
    order = fm.ordered([0.0, 0.0, 0.0])
    bearings = np.rad2deg(fm.relative([0.0, 0.0, 0.0])[order, 1])
    np.testing.assert_allclose(bearings, [0, -45, 45, -90, 90], atol=1e-9)
    # distance first: from a point near the left frontier, that one is the goal
    i = fm.nearest([0.0, 0.8, 0.0])
    np.testing.assert_allclose(fm.frontiers[i], [0.0, R], atol=1e-12)


def test_top_k_features():
    fm = FrontierMap(P)
    fm.add([[2.0, 0.0], [0.0, 1.0]])
    feats, mask = fm.top_k([0.0, 0.0, math.pi / 2], 4)
    assert feats.shape == (4, 4)
    np.testing.assert_array_equal(mask, [True, True, False, False])
    # nearest is (0, 1): straight ahead of a robot facing +y
    np.testing.assert_allclose(feats[0], [1.0, 0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(feats[1], [0.0, -2.0, 2.0, -math.pi / 2], atol=1e-12)
    np.testing.assert_array_equal(feats[2:], 0.0)


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "pose, ranges, angles, max_range, match",
    [
        ([np.nan, 0.0, 0.0], FREE, ANGLES, R, "pose"),
        ([0.0, 0.0], FREE, ANGLES, R, "pose"),
        ([0.0, 0.0, 0.0], FREE[None, :], ANGLES, R, "ranges"),
        ([0.0, 0.0, 0.0], FREE, ANGLES[:-1], R, "angles"),
        ([0.0, 0.0, 0.0], np.where(np.arange(181) == 3, np.nan, FREE), ANGLES, R, "ranges"),
        ([0.0, 0.0, 0.0], -FREE, ANGLES, R, "ranges"),
        ([0.0, 0.0, 0.0], FREE, ANGLES, 0.0, "max_range"),
        ([0.0, 0.0, 0.0], FREE, ANGLES, math.nan, "max_range"),
    ],
)
def test_bad_inputs_raise(pose, ranges, angles, max_range, match):
    fm = FrontierMap(P)
    with pytest.raises(ValueError, match=match):
        fm.update(pose, ranges, angles, max_range)


# ---------------------------------------------------------------------- invariants
@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-2, 2),
            st.floats(-2, 2),
            st.floats(-math.pi, math.pi),
            st.integers(0, 2**31 - 1),
            st.booleans(),
        ),
        min_size=1,
        max_size=12,
    )
)
def test_frontier_map_invariants(steps):
    fm = FrontierMap(P)
    for x, y, th, seed, give_up in steps:
        rng = np.random.default_rng(seed)
        ranges = np.where(rng.random(181) < 0.3, rng.uniform(0.1, R, 181), R)
        pose = np.array([x, y, th])
        updated = fm.update(pose, ranges, ANGLES, R)
        f = fm.frontiers
        assert f.shape == (len(fm), 2) and fm.ages.shape == (len(fm),)
        assert np.all(fm.ages >= 0) and np.all(np.isfinite(f))
        if updated:
            # nothing kept lies inside the area this scan covers (Fig. 7)
            assert not covered_mask(f, pose, ranges, ANGLES, R, P.coverage_margin).any()
        if len(fm) > 1:  # merged: no near-duplicates
            d = np.hypot(*(f[:, None, :] - f[None, :, :]).transpose(2, 0, 1))
            assert d[np.triu_indices(len(fm), 1)].min() > P.merge_distance
        if fm.blacklist.shape[0] and len(fm):
            d = np.hypot(*(f[:, None, :] - fm.blacklist[None, :, :]).transpose(2, 0, 1))
            assert d.min() > P.blacklist_radius
        if give_up and len(fm):
            fm.give_up(int(rng.integers(len(fm))))
