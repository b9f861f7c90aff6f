"""The planner extension: GridPlanner, look-ahead, attraction along a path, landmark
merging, frontiers on obstacles, and ExplorerCore with ``use_planner`` escaping a local
minimum of the potential field."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from explore_sim import box, cast, simulate

from acslam_gym.explore import (
    EVENT_GAVE_UP,
    EVENT_REPLANNED,
    ExploreParams,
    ExplorerCore,
    FrontierMap,
    GridPlanner,
    attractive,
    attractive_along,
    default_scan_angles,
    discard_on_obstacles,
    lookahead_point,
    merge_landmarks,
    path_length,
)

R = 1.10
ANGLES = default_scan_angles(181)
P = ExploreParams.paper(R, use_planner=True)


def scanned_planner(pose, walls, circles=None, params=P) -> GridPlanner:
    planner = GridPlanner(params)
    pose = np.asarray(pose, float)
    planner.add_scan(pose, cast(pose, ANGLES, R, walls, circles), ANGLES, R)
    return planner


# ---------------------------------------------------------------------- the grid
def test_add_scan_marks_known_free_cells_and_walls():
    walls = box(-0.5, -2.0, 0.9, 2.0)  # a wall 0.9 m ahead
    planner = scanned_planner([0.0, 0.0, 0.0], walls)
    assert planner.n_scans == 1
    xs, ys = planner.cell_centres()
    known, wall = planner.known, planner.walls
    col = lambda x: int(np.argmin(np.abs(xs - x)))  # noqa: E731
    row = lambda y: int(np.argmin(np.abs(ys - y)))  # noqa: E731
    assert known[row(0.0), col(0.5)]  # in front, before the wall
    assert not known[row(0.0), col(-0.3)]  # behind the 180-degree LRF
    assert not known[row(0.0), col(1.2)]  # behind the wall
    assert wall[row(0.0), col(0.9)] or wall[row(0.0), col(0.9) - 1]
    # the clearance grows away from the wall
    clear = planner.clearance(np.zeros((0, 2)), None)
    assert clear[row(0.0), col(0.2)] > clear[row(0.0), col(0.7)]
    assert clear[row(0.0), col(0.7)] == pytest.approx(0.2, abs=planner.resolution)


def test_grid_grows_and_keeps_what_it_knew():
    walls = box(-5, -5, 5, 5)
    planner = scanned_planner([0.0, 0.0, 0.0], walls)
    n_known = int(planner.known.sum())
    planner.add_scan(np.array([3.0, 3.0, 0.0]), cast(np.array([3.0, 3.0, 0.0]), ANGLES, R, walls),
                     ANGLES, R)
    assert planner.known.sum() > n_known
    planner.reset()
    assert planner.n_scans == 0 and planner.known.size == 0


def test_plan_straight_line_in_free_space():
    walls = box(-3, -3, 3, 3)
    planner = scanned_planner([0.0, 0.0, 0.0], walls)
    frontiers = np.array([[1.0, 0.0], [0.0, 1.0], [-2.0, 0.0]])
    plan = planner.plan([0.0, 0.0, 0.0], frontiers, np.zeros((0, 2)))
    assert plan.distances[0] == pytest.approx(1.0, abs=0.08)
    assert plan.distances[1] == pytest.approx(1.0, abs=0.08)
    assert math.isinf(plan.distances[2])  # behind the robot: unknown space
    path = plan.paths[0]
    np.testing.assert_allclose(path[0], [0.0, 0.0])
    np.testing.assert_allclose(path[-1], [1.0, 0.0])
    # away from obstacles the cost is the length (from the robot's cell centre)
    assert path_length(path) == pytest.approx(plan.distances[0], abs=planner.resolution)
    assert plan.paths[2] is None


def test_plan_goes_around_a_landmark_with_clearance():
    walls = box(-3, -3, 3, 3)
    lms = np.array([[0.6, 0.0]])
    planner = scanned_planner([0.0, 0.0, 0.0], walls)
    goal = np.array([[1.05, 0.0]])
    plan = planner.plan([0.0, 0.0, 0.0], goal, lms)
    path = plan.paths[0]
    assert path is not None and plan.distances[0] > 1.05 + 0.1  # a detour
    hard = P.robot_radius + P.planner_margin + P.landmark_radius
    d = np.hypot(*(path[1:-1] - lms[0]).T)
    assert d.min() >= hard - planner.resolution


def test_plan_without_frontiers_and_want():
    walls = box(-3, -3, 3, 3)
    planner = scanned_planner([0.0, 0.0, 0.0], walls)
    empty = planner.plan([0.0, 0.0, 0.0], np.zeros((0, 2)), np.zeros((0, 2)))
    assert empty.distances.shape == (0,) and empty.paths == ()
    f = np.array([[1.0, 0.0], [0.0, 1.0]])
    plan = planner.plan([0.0, 0.0, 0.0], f, np.zeros((0, 2)), want=[1])
    assert plan.paths[0] is None and plan.paths[1] is not None
    assert np.all(np.isfinite(plan.distances))


def test_near_obstacle():
    walls = box(-0.5, -2.0, 0.9, 2.0)
    planner = scanned_planner([0.0, 0.0, 0.0], walls)
    pts = np.array([[0.85, 0.0], [0.3, 0.0], [0.3, 0.52]])
    near = planner.near_obstacle(pts, 0.1, landmarks=np.array([[0.3, 0.6]]))
    np.testing.assert_array_equal(near, [True, False, True])


# ---------------------------------------------------------------------- path following
def test_lookahead_point_on_a_polyline():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    point, remaining = lookahead_point(path, [0.2, 0.1], 0.5)
    np.testing.assert_allclose(point, [0.7, 0.0])
    assert remaining == pytest.approx(0.1 + 1.8)
    point, remaining = lookahead_point(path, [0.9, 0.0], 0.5)
    np.testing.assert_allclose(point, [1.0, 0.4])
    point, remaining = lookahead_point(path, [1.0, 0.95], 0.5)  # near the end
    np.testing.assert_allclose(point, [1.0, 1.0])
    assert remaining == pytest.approx(0.05)
    point, remaining = lookahead_point(path[:1], [0.0, 3.0], 0.5)
    np.testing.assert_allclose(point, [0.0, 0.0]) and remaining == pytest.approx(3.0)


@pytest.mark.parametrize("d", [0.1, 0.3, 0.6, 2.0])
def test_attractive_along_a_straight_path_is_eq_17_18(d):
    goal = np.array([d, 0.0])
    np.testing.assert_allclose(
        attractive_along([0.0, 0.0], goal, d, P), attractive([0.0, 0.0], goal, P), atol=1e-12
    )


def test_attractive_along_points_at_the_waypoint_with_the_path_magnitude():
    v = attractive_along([0.0, 0.0], [0.0, 0.3], 2.0, P)  # far along the path: full pull
    np.testing.assert_allclose(v, [0.0, P.alpha * P.s_G])
    v = attractive_along([0.0, 0.0], [0.0, 0.0], 0.5, P, goal=[1.0, 0.0])  # on the waypoint
    np.testing.assert_allclose(v, [P.alpha * (0.5 - P.r_G), 0.0])
    with pytest.raises(ValueError, match="remaining"):
        attractive_along([0.0, 0.0], [1.0, 0.0], -1.0, P)


# ---------------------------------------------------------------------- landmarks
def test_merge_landmarks_keeps_the_nearest_copy():
    lms = np.array([[2.0, 0.0], [1.0, 0.0], [1.05, 0.0], [1.0, 0.1], [3.0, 0.0]])
    radii = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    out, rad = merge_landmarks(lms, radii, [0.0, 0.0, 0.0], 0.2)
    np.testing.assert_allclose(out, [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    np.testing.assert_allclose(rad, [0.2, 0.1, 0.5])
    same, _ = merge_landmarks(lms, None, [0.0, 0.0, 0.0], 0.0)
    assert same is lms
    # a chain a-b-c with a-b and b-c close but a-c not: greedy keeps a and c
    chain = np.array([[1.0, 0.0], [1.15, 0.0], [1.3, 0.0]])
    out, _ = merge_landmarks(chain, None, [0.0, 0.0], 0.2)
    np.testing.assert_allclose(out, [[1.0, 0.0], [1.3, 0.0]])


def test_duplicated_landmarks_do_not_add_up_in_the_core():
    core = ExplorerCore(P)
    free = np.full(181, R)
    one = core.step([0.0, 0.0, 0.0], [[0.5, 0.1]], free, ANGLES, R).state.repulsive
    core.reset()
    five = core.step([0.0, 0.0, 0.0], [[0.5, 0.1]] * 5, free, ANGLES, R).state
    np.testing.assert_allclose(five.repulsive, one)
    assert five.obstacles.shape == (1, 2)


def test_frontier_map_discard_and_frontiers_on_obstacles():
    walls = box(-0.5, -2.0, 0.9, 2.0)
    planner = scanned_planner([0.0, 0.0, 0.0], walls)
    fm = FrontierMap(P)
    fm.add([[0.87, 0.5], [0.3, 0.0], [0.3, 1.2]])
    removed = discard_on_obstacles(fm, planner, np.array([[0.3, 1.3]]), None, P)
    assert sorted(map(tuple, removed.round(6))) == [(0.3, 1.2), (0.87, 0.5)]
    np.testing.assert_allclose(fm.frontiers, [[0.3, 0.0]])
    with pytest.raises(ValueError, match="mask"):
        fm.discard([True, False])
    off = dataclasses.replace(P, frontier_clearance=0.0)
    assert discard_on_obstacles(fm, planner, np.zeros((0, 2)), None, off).shape == (0, 2)


# ---------------------------------------------------------------------- the core
def _trap(params):
    """Goal straight behind a post, everything symmetric: the field alone stalls."""
    walls = box(-0.6, -0.75, 2.2, 0.75)
    post = np.array([[0.8, 0.0, 0.06]])
    core = ExplorerCore(params)
    core.frontier_map.add([1.5, 0.0])
    record: list = []
    k, pose, cmd = simulate(core, [0.0, 0.0, 0.0], walls, ANGLES, R, post, steps=2000,
                            record=record)
    return core, record, cmd, post


def test_field_alone_gives_the_trap_up():
    _, record, cmd, _ = _trap(ExploreParams.paper(R))
    assert cmd.done and cmd.state.n_given_up == 1
    assert any(EVENT_GAVE_UP in rec[3].state.events for rec in record)


def test_planner_escapes_the_trap_within_the_bound():
    core, record, cmd, post = _trap(P)
    events = [(rec[0], rec[3].state.events) for rec in record if rec[3].state.events]
    assert cmd.done and cmd.state.n_given_up == 0, events
    replanned = [k for k, e in events if EVENT_REPLANNED in e]
    assert len(replanned) == 1
    # the first stall comes within the documented bound, then the robot goes round
    assert replanned[0] <= (math.floor(1.5 / P.stall_progress) + 1) * P.stall_steps
    poses = np.array([rec[1] for rec in record])
    assert poses[:, 0].max() > 1.3  # past the post
    gap = np.hypot(*(poses[:, :2] - post[0, :2]).T) - post[0, 2]
    assert gap.min() > P.robot_radius  # never touched the post
    assert np.abs(poses[:, 1]).max() < 0.75 - P.robot_radius  # nor the walls
    paths = [rec[3].state.path for rec in record if rec[3].state.path is not None]
    assert paths, "the planner never produced a path"


def test_planner_run_is_deterministic():
    a = _trap(P)[1]
    b = _trap(P)[1]
    assert len(a) == len(b)
    np.testing.assert_array_equal(np.array([r[1] for r in a]), np.array([r[1] for r in b]))


@pytest.mark.parametrize(
    "field, value",
    [
        ("planner_resolution", 0.0),
        ("planner_goal_radius", -1.0),
        ("planner_lookahead", math.inf),
        ("planner_margin", -0.1),
        ("landmark_merge_distance", -0.1),
        ("replan_steps", 0),
        ("replan_steps", 1.5),
    ],
)
def test_planner_params_are_validated(field, value):
    with pytest.raises(ValueError, match=field):
        ExploreParams(**{field: value})


def test_initial_turn_looks_behind_first():
    walls = box(-2.0, -2.0, 2.0, 2.0)
    params = ExploreParams.paper(R, use_planner=True, initial_turn=math.pi)
    core = ExplorerCore(params)
    record: list = []
    simulate(core, [0.0, 0.0, 0.0], walls, ANGLES, R, steps=40, record=record)
    turn_steps = math.ceil(math.pi / (params.omega_max * params.dt))
    cmds = np.array([[rec[3].v, rec[3].omega] for rec in record])
    np.testing.assert_allclose(cmds[:turn_steps], [[0.0, params.omega_max]] * turn_steps)
    assert np.any(cmds[turn_steps:, 0] > 0)  # then it drives
    # frontiers all round: some lie behind the start heading
    after = record[turn_steps][3].state.frontiers
    assert np.any(after[:, 0] < -0.5)


def test_initial_turn_is_bounded_when_the_heading_does_not_follow():
    params = ExploreParams.paper(R, initial_turn=math.pi)
    core = ExplorerCore(params)
    free = np.full(181, R)
    bound = math.ceil(2 * math.pi / (params.omega_max * params.dt)) + 1
    cmds = [core.step([0.0, 0.0, 0.0], None, free, ANGLES, R) for _ in range(bound + 3)]
    turning = [c.v == 0.0 and c.omega == params.omega_max for c in cmds]
    assert all(turning[: bound - 1]) and not any(turning[bound:])
    assert cmds[-1].v > 0  # the frontier straight ahead


def test_paper_literal_switches_the_new_extensions_off():
    p = ExploreParams.paper_literal()
    assert p.use_planner is False and p.landmark_merge_distance == 0.0
    assert p.initial_turn == 0.0


# ---------------------------------------------------------------------- path smoothing
def _segments_clear(path, lms, clearance):
    """Smallest distance of the straight segments of ``path`` (sampled every 1 cm) to
    the landmark centres."""
    pts = np.concatenate([np.linspace(a, b, max(2, int(np.hypot(*(b - a)) / 0.01)))
                          for a, b in zip(path[:-1], path[1:], strict=True)])
    return float(np.min(np.hypot(*(pts[:, None, :] - lms[None]).transpose(2, 0, 1))))


def test_shortcut_path_straightens_the_grid_staircase():
    walls = box(-3, -3, 3, 3)
    planner = scanned_planner([0.0, 0.0, 0.0], walls,
                              params=dataclasses.replace(P, path_smoothing=True))
    rough = scanned_planner([0.0, 0.0, 0.0], walls)
    goal = np.array([[0.9, 0.35]])  # not on a grid line: the raw path is a staircase
    smooth_path = planner.plan([0.0, 0.0, 0.0], goal, np.zeros((0, 2))).paths[0]
    raw_path = rough.plan([0.0, 0.0, 0.0], goal, np.zeros((0, 2))).paths[0]
    assert smooth_path.shape[0] <= 4 < raw_path.shape[0]
    assert path_length(smooth_path) <= path_length(raw_path)
    assert path_length(smooth_path) == pytest.approx(float(np.hypot(0.9, 0.35)), abs=0.08)


def test_shortcut_path_keeps_the_clearance_around_a_landmark():
    walls = box(-3, -3, 3, 3)
    lms = np.array([[0.6, 0.0]])
    prm = dataclasses.replace(P, path_smoothing=True)
    planner = scanned_planner([0.0, 0.0, 0.0], walls, params=prm)
    path = planner.plan([0.0, 0.0, 0.0], np.array([[1.05, 0.0]]), lms).paths[0]
    assert path is not None and path.shape[0] >= 3  # a corner to go round the post
    hard = prm.robot_radius + prm.planner_margin + prm.landmark_radius
    # the straight segments between the kept cells, not only the cells, keep clear
    assert _segments_clear(path[1:-1], lms, hard) >= hard - planner.resolution


def test_shortcut_path_on_a_hand_made_grid():
    from acslam_gym.explore.planner import shortcut_path

    free = np.ones((5, 9), dtype=bool)
    free[1:4, 4] = False  # a wall in the middle, open at rows 0 and 4
    clear = np.ones((5, 9))
    rows = np.array([2, 1, 0, 0, 0, 0, 1, 2])
    cols = np.array([1, 2, 3, 4, 5, 6, 7, 8])
    keep = shortcut_path(rows, cols, free, clear, 0.5)
    assert keep[0] == 0 and keep[-1] == rows.size - 1
    # every kept segment crosses free cells only: the wall cell (row 1..3, col 4) is avoided
    assert all(not (rows[a] > 0 and rows[b] > 0 and cols[a] < 4 < cols[b])
               for a, b in zip(keep[:-1], keep[1:], strict=True))
    assert keep.size < rows.size
    # off the path every cell is tight: a shortcut may not leave the path's cells, so
    # both corners of the top run stay, and the straight run between them is one segment
    tight = np.full((5, 9), 0.1)
    tight[rows, cols] = 1.0
    keep_tight = shortcut_path(rows, cols, free, tight, 0.5)
    assert {2, 5} <= set(keep_tight.tolist()) and not {3, 4} & set(keep_tight.tolist())
