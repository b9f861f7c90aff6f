"""Section 5: Eq. 17-22 at their case boundaries, the capped repulsion, and (v, omega)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acslam_gym.explore import (
    ExploreParams,
    attractive,
    field_on_grid,
    repulsive,
    repulsive_points,
    repulsive_terms,
    to_velocity_command,
    total_field,
)

P = ExploreParams()
EPS = 1e-6
# a direction that is not axis-aligned, so both components are exercised
DIRECTION = np.array([math.cos(0.6), math.sin(0.6)])
coord = st.floats(-5.0, 5.0, allow_nan=False)


def _norm(v):
    return float(np.hypot(*np.asarray(v)[..., :2].T))


# ---------------------------------------------------------------------- Eq. 17-18
@pytest.mark.parametrize(
    "d, expected",
    [
        (0.0, 0.0),
        (P.r_G - EPS, 0.0),  # first case
        (P.r_G, 0.0),  # second case starts at 0: continuous
        (P.r_G + 0.1, P.alpha * 0.1),
        (P.s_G + P.r_G - EPS, P.alpha * (P.s_G - EPS)),
        (P.s_G + P.r_G, P.alpha * P.s_G),
        (P.s_G + P.r_G + EPS, P.alpha * P.s_G),  # third case
        (10.0, P.alpha * P.s_G),
    ],
)
def test_attractive_case_boundaries(d, expected):
    robot = np.array([0.3, -0.2])
    goal = robot + d * DIRECTION
    v = attractive(robot, goal, P)
    assert v.shape == (2,)
    assert np.all(np.isfinite(v))
    assert _norm(v) == pytest.approx(expected, abs=1e-9)
    if expected > 0:  # (cos th, sin th) points to the goal
        np.testing.assert_allclose(v / _norm(v), DIRECTION, atol=1e-9)


def test_attractive_without_goal_is_zero():
    np.testing.assert_array_equal(attractive([1.0, 2.0], None, P), [0.0, 0.0])


def test_attractive_at_the_goal_is_finite_zero():
    v = attractive([1.0, 2.0], [1.0, 2.0], P)
    np.testing.assert_array_equal(v, [0.0, 0.0])


def test_attractive_components_follow_eq17_18():
    robot = np.zeros(2)
    goal = np.array([0.3, 0.4])  # d = 0.5, theta = atan2(0.4, 0.3)
    v = attractive(robot, goal, P)
    th = math.atan2(0.4, 0.3)
    np.testing.assert_allclose(
        v, [P.alpha * (0.5 - P.r_G) * math.cos(th), P.alpha * (0.5 - P.r_G) * math.sin(th)]
    )


# ---------------------------------------------------------------------- Eq. 19-20
@pytest.mark.parametrize(
    "d, expected",
    [
        (P.r_O - EPS, P.repulsion_cap),  # first case: capped "infinity"
        (P.r_O, P.beta * P.s_O),  # second case starts at its maximum
        (P.r_O + EPS, P.beta * (P.s_O - EPS)),
        (P.r_O + 0.1, P.beta * (P.s_O - 0.1)),
        (P.s_O + P.r_O - EPS, P.beta * EPS),
        (P.s_O + P.r_O, 0.0),  # continuous at the outer edge
        (P.s_O + P.r_O + EPS, 0.0),  # third case (d > s_O + r_O, the typo fixed)
        (10.0, 0.0),
    ],
)
def test_repulsive_case_boundaries(d, expected):
    obstacle = np.array([[1.0, 1.0]])
    robot = obstacle[0] - d * DIRECTION  # the robot sits at angle th + pi from the obstacle
    v = repulsive(robot, obstacle, P)
    assert np.all(np.isfinite(v))
    assert _norm(v) == pytest.approx(expected, abs=1e-9)
    if expected > 0:  # pointing away from the obstacle: -(cos th, sin th)
        np.testing.assert_allclose(v / _norm(v), -DIRECTION, atol=1e-9)


def test_repulsive_third_case_uses_s_O_not_s_G():
    # make s_G + r_G much larger than s_O + r_O: with the paper's typo the repulsion would
    # be undefined between the two radii; with the fix it is zero there
    p = dataclasses.replace(P, s_G=2.0)
    d = 0.5 * ((p.s_O + p.r_O) + (p.s_G + p.r_G))
    v = repulsive([0.0, 0.0], [[d, 0.0]], p)
    np.testing.assert_array_equal(v, [0.0, 0.0])


def test_repulsive_on_top_of_obstacle_is_finite_and_uses_fallback():
    v = repulsive([2.0, 3.0], [[2.0, 3.0]], P)
    np.testing.assert_allclose(v, [P.repulsion_cap, 0.0])  # default fallback +x
    v = repulsive([2.0, 3.0], [[2.0, 3.0]], P, fallback=[0.0, -2.0])
    np.testing.assert_allclose(v, [0.0, -P.repulsion_cap])


def test_paper_style_cap_uses_the_signs_of_eq19_20():
    p = dataclasses.replace(P, repulsion_style="paper")
    obstacle = np.array([[0.0, 0.0]])
    robot = np.array([0.1, -0.05])  # inside r_O, to the lower right of the obstacle
    v = repulsive(robot, obstacle, p)
    # theta (robot -> obstacle) points up-left: -sign(cos) = +, -sign(sin) = -
    np.testing.assert_allclose(v, [p.repulsion_cap, -p.repulsion_cap])
    # axis-aligned: sign(sin th) = 0, the y component vanishes
    v = repulsive([0.0, 0.1], obstacle, p)
    np.testing.assert_allclose(v, [0.0, p.repulsion_cap], atol=1e-12)
    # outside r_O the paper style is the ordinary ramp
    d = p.r_O + 0.1
    np.testing.assert_allclose(repulsive([d, 0.0], obstacle, p), repulsive([d, 0.0], obstacle, P))


def test_repulsive_sums_over_obstacles_and_handles_none():
    obs = np.array([[0.5, 0.0], [-0.5, 0.0], [0.0, 0.45]])
    terms = repulsive_terms([0.0, 0.0], obs, P)
    assert terms.shape == (3, 2)
    np.testing.assert_allclose(repulsive([0.0, 0.0], obs, P), terms.sum(axis=0))
    # the two x-symmetric obstacles cancel
    np.testing.assert_allclose(terms[0] + terms[1], [0.0, 0.0], atol=1e-12)
    np.testing.assert_array_equal(repulsive([0.0, 0.0], None, P), [0.0, 0.0])
    np.testing.assert_array_equal(repulsive([0.0, 0.0], np.zeros((0, 2)), P), [0.0, 0.0])


def test_repulsive_per_obstacle_radius():
    # a big landmark: its r_O grows with its radius
    v = repulsive([0.0, 0.0], [[0.6, 0.0]], P, radii=[0.4])
    assert _norm(v) == pytest.approx(P.repulsion_cap)
    v = repulsive([0.0, 0.0], [[0.4, 0.0]], P, radii=[0.0])
    r_O = P.robot_radius + P.obstacle_margin  # 0.30 < 0.4 < 0.55: on the ramp
    assert _norm(v) == pytest.approx(P.beta * (P.s_O + r_O - 0.4))
    # and the two obstacles of different size each get their own r_O
    terms = repulsive_terms([0.0, 0.0], [[0.4, 0.0], [-0.4, 0.0]], P, radii=[0.0, 0.2])
    assert _norm(terms[0]) == pytest.approx(P.beta * (P.s_O + r_O - 0.4))
    assert _norm(terms[1]) == pytest.approx(P.repulsion_cap)
    with pytest.raises(ValueError, match="radii"):
        repulsive([0.0, 0.0], [[0.6, 0.0]], P, radii=[0.1, 0.2])


# ---------------------------------------------------------------------- hit points
def _wall_points(x: float, n: int) -> np.ndarray:
    """n points of a vertical wall at x, y in [-1, 1]."""
    return np.column_stack([np.full(n, x), np.linspace(-1.0, 1.0, n)])


def test_repulsive_points_strongest_pushes_like_the_nearest_point():
    d = P.r_W + 0.1
    wall = _wall_points(d, 201)
    v = repulsive_points([0.0, 0.0], wall, P)
    np.testing.assert_allclose(v, [-P.beta_W * (P.s_W + P.r_W - d), 0.0], atol=1e-9)
    # independent of how many beams see the wall
    v2 = repulsive_points([0.0, 0.0], _wall_points(d, 21), P)
    np.testing.assert_allclose(v2, v, atol=1e-9)


def test_repulsive_points_normalisations():
    d = P.r_W + 0.1
    wall = _wall_points(d, 201)
    strongest = repulsive_points([0.0, 0.0], wall, P)
    summed = repulsive_points([0.0, 0.0], wall, dataclasses.replace(P, wall_normalisation="sum"))
    mean = repulsive_points([0.0, 0.0], wall, dataclasses.replace(P, wall_normalisation="mean"))
    assert _norm(summed) > 5 * _norm(strongest)  # the plain sum overpowers everything
    assert 0 < _norm(mean) <= _norm(strongest) + 1e-12
    for v in (strongest, summed, mean):
        assert v[0] < 0 and abs(v[1]) < 1e-9


def test_repulsive_points_cap_and_corner():
    v = repulsive_points([0.0, 0.0], _wall_points(0.1, 101), P)  # inside r_W
    assert _norm(v) == pytest.approx(P.wall_cap)
    corner = np.vstack([_wall_points(0.4, 101), _wall_points(0.4, 101)[:, ::-1]])
    v = repulsive_points([0.0, 0.0], corner, P)
    np.testing.assert_allclose(v / _norm(v), -np.array([1.0, 1.0]) / math.sqrt(2), atol=1e-9)
    np.testing.assert_array_equal(repulsive_points([0.0, 0.0], None, P), [0.0, 0.0])


# ---------------------------------------------------------------------- Eq. 21-22
def test_total_field_is_the_sum():
    pos = np.array([0.2, 0.1])
    goal = np.array([2.0, 1.0])
    obs = np.array([[0.6, 0.2]])
    hits = _wall_points(-0.4, 11)
    expected = attractive(pos, goal, P) + repulsive(pos, obs, P) + repulsive_points(pos, hits, P)
    np.testing.assert_allclose(total_field(pos, goal, obs, P, hit_points=hits), expected)
    off = dataclasses.replace(P, use_scan_points=False)
    np.testing.assert_allclose(
        total_field(pos, goal, obs, off, hit_points=hits),
        attractive(pos, goal, P) + repulsive(pos, obs, P),
    )


def test_field_is_vectorised_and_grid_matches_pointwise():
    goal = np.array([1.0, 0.5])
    obs = np.array([[0.4, 0.3], [-0.2, -0.5]])
    hits = _wall_points(0.9, 15)
    X, Y, U, V = field_on_grid([0.0, 0.0], 1.0, 9, goal, obs, P, hit_points=hits)
    assert X.shape == Y.shape == U.shape == V.shape == (9, 9)
    assert X.min() == pytest.approx(-1.0) and X.max() == pytest.approx(1.0)
    for i, j in [(0, 0), (4, 4), (2, 7), (8, 3)]:
        v = total_field([X[i, j], Y[i, j]], goal, obs, P, hit_points=hits)
        np.testing.assert_allclose([U[i, j], V[i, j]], v, atol=1e-12)
    batch = np.random.default_rng(0).uniform(-2, 2, size=(4, 5, 2))
    assert total_field(batch, goal, obs, P, hit_points=hits).shape == (4, 5, 2)


def test_field_on_grid_rejects_bad_inputs():
    with pytest.raises(ValueError, match="n must"):
        field_on_grid([0.0, 0.0], 1.0, 1, None, None, P)
    with pytest.raises(ValueError, match="half_width"):
        field_on_grid([0.0, 0.0], -1.0, 5, None, None, P)


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, coord, coord, st.sampled_from(["radial", "paper"]))
def test_field_finite_and_bounded_everywhere(px, py, gx, gy, ox, oy, style):
    p = dataclasses.replace(P, repulsion_style=style)
    pos = np.array([px, py])
    a = attractive(pos, [gx, gy], p)
    r = repulsive(pos, [[ox, oy]], p)
    w = repulsive_points(pos, [[ox, oy], [gx, gy]], p)
    for v in (a, r, w):
        assert np.all(np.isfinite(v))
    assert _norm(a) <= p.alpha * p.s_G + 1e-9
    bound = p.repulsion_cap * (math.sqrt(2) if style == "paper" else 1.0)
    assert _norm(r) <= bound + 1e-9
    assert _norm(w) <= p.wall_cap + 1e-9
    # exactly on top of things too
    assert np.all(np.isfinite(total_field(pos, pos, [pos], p, hit_points=[pos])))


def test_field_functions_reject_bad_shapes_and_nan():
    with pytest.raises(ValueError, match="pos"):
        attractive([1.0, 2.0, 3.0], [0.0, 0.0], P)
    with pytest.raises(ValueError, match="goal"):
        attractive([1.0, 2.0], [np.nan, 0.0], P)
    with pytest.raises(ValueError, match="obstacles"):
        repulsive([0.0, 0.0], [1.0, 2.0, 3.0], P)
    with pytest.raises(ValueError, match="obstacles"):
        repulsive([0.0, 0.0], [[np.nan, 0.0]], P)
    with pytest.raises(ValueError, match="hit_points"):
        repulsive_points([0.0, 0.0], np.zeros((3, 3)), P)
    with pytest.raises(ValueError, match="fallback"):
        repulsive([0.0, 0.0], [[0.0, 0.0]], P, fallback=[0.0, 0.0])


# ---------------------------------------------------------------------- Eq. 22 -> (v, omega)
def test_velocity_goal_ahead_drives_straight_at_clipped_speed():
    v, w = to_velocity_command(0.3, 0.0, [0.0, 0.0, 0.0], P)
    assert v == pytest.approx(0.3) and w == pytest.approx(0.0)
    v, w = to_velocity_command(5.0, 0.0, [0.0, 0.0, 0.0], P)
    assert v == pytest.approx(P.v_max) and w == pytest.approx(0.0)


def test_velocity_small_heading_error_is_proportional():
    err = 0.2
    theta = 1.0
    speed = 0.3
    v, w = to_velocity_command(
        speed * math.cos(theta + err), speed * math.sin(theta + err), [0, 0, theta], P
    )
    assert w == pytest.approx(P.k_omega * err)
    assert v == pytest.approx(speed * math.cos(err))


@pytest.mark.parametrize(
    "err, sign", [(math.pi / 2, 1.0), (-math.pi / 2, -1.0), (2.0, 1.0), (-2.5, -1.0)]
)
def test_velocity_turns_on_the_spot_when_field_points_sideways_or_back(err, sign):
    theta = -2.8  # theta + err crosses -pi: exercises the wrapping
    v, w = to_velocity_command(math.cos(theta + err), math.sin(theta + err), [1, 1, theta], P)
    assert v == pytest.approx(0.0, abs=1e-9)
    assert w == pytest.approx(sign * P.omega_max)


def test_velocity_heading_deadband_drives_straight_on_small_errors():
    # extension heading_deadband: |e| <= deadband -> omega = 0 (speed still s cos e);
    # beyond it the paper's proportional turn
    prm = dataclasses.replace(P, heading_deadband=0.25)
    cases = [(0.2, 0.0), (-0.25, 0.0), (0.3, P.k_omega * 0.3), (-0.4, -P.k_omega * 0.4)]
    for err, w_expected in cases:
        v, w = to_velocity_command(0.3 * math.cos(err), 0.3 * math.sin(err), [0, 0, 0.0], prm)
        assert w == pytest.approx(w_expected)
        assert v == pytest.approx(0.3 * math.cos(err))


def test_velocity_zero_field_stops():
    assert to_velocity_command(0.0, 0.0, [0.0, 0.0, 1.0], P) == (0.0, 0.0)


def test_velocity_rejects_bad_input():
    with pytest.raises(ValueError, match="field"):
        to_velocity_command(math.nan, 0.0, [0, 0, 0], P)
    with pytest.raises(ValueError, match="pose"):
        to_velocity_command(1.0, 0.0, [0, math.nan, 0], P)
    with pytest.raises(ValueError, match="pose"):
        to_velocity_command(1.0, 0.0, [0, 0], P)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-100, 100, allow_nan=False),
    st.floats(-100, 100, allow_nan=False),
    st.floats(-10, 10, allow_nan=False),
)
def test_velocity_limits_hold(dx, dy, theta):
    v, w = to_velocity_command(dx, dy, [0.0, 0.0, theta], P)
    assert 0.0 <= v <= P.v_max
    assert abs(w) <= P.omega_max
    assert math.isfinite(v) and math.isfinite(w)
