"""The planner's and explorer's fast paths give what the plain formulations give, bit for bit.

Each fast path (a graph built from diagonals, the clearance kept between plans, paths traced
on demand, the cached path geometry, the one-float angle wrap, the vectorised obstacle test)
is checked against the straightforward code it replaces, written out here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from explore_sim import box, cast
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from acslam_gym.angles import wrap_angle
from acslam_gym.explore import (
    ExploreParams,
    GridPlanner,
    PathGeometry,
    default_scan_angles,
    lookahead_point,
)
from acslam_gym.explore.frontiers import wrap_scalar
from acslam_gym.explore.planner import _search

R = 1.10
ANGLES = default_scan_angles(181)
P = ExploreParams.paper(R, use_planner=True)


def _search_coo(free, cost, h, start):
    """Dijkstra on the grid graph built edge list by edge list (the plain formulation)."""
    ny, nx = free.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, wts = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = max(0, -dr), ny - max(0, dr)
        c0, c1 = max(0, -dc), nx - max(0, dc)
        a = (slice(r0, r1), slice(c0, c1))
        b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        ok = free[a] & free[b]
        if dr and dc:
            ok &= free[r0 + dr : r1 + dr, c0:c1] & free[r0:r1, c0 + dc : c1 + dc]
        step = h * (math.sqrt(2.0) if dr and dc else 1.0)
        rows.append(idx[a][ok])
        cols.append(idx[b][ok])
        wts.append(step * 0.5 * (cost[a][ok] + cost[b][ok]))
    n = ny * nx
    graph = coo_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    ).tocsr()
    return dijkstra(graph, directed=False, indices=int(idx[start]), return_predecessors=True)


@pytest.mark.parametrize("seed", range(12))
def test_search_matches_the_edge_list_graph_including_ties(seed):
    rng = np.random.default_rng(seed)
    ny, nx = (int(v) for v in rng.integers(1, 40, 2))
    if seed < 3:
        nx = seed + 1  # one and two columns: the edge-list path
    free = rng.random((ny, nx)) < 0.8
    # few distinct costs: many equal-cost paths, so the tie-breaking is exercised
    cost = rng.choice([1.0, 1.0, 1.0, 2.5, 5.0], size=(ny, nx))
    start = (int(rng.integers(ny)), int(rng.integers(nx)))
    free[start] = True
    dist, pred, s = _search(free, cost, 0.05, start)
    ref_dist, ref_pred = _search_coo(free, cost, 0.05, start)
    assert s == start[0] * nx + start[1]
    np.testing.assert_array_equal(dist.ravel(), ref_dist)
    np.testing.assert_array_equal(pred, ref_pred)


def _scanned(poses, walls, circles=None) -> GridPlanner:
    planner = GridPlanner(P)
    for pose in poses:
        pose = np.asarray(pose, float)
        planner.add_scan(pose, cast(pose, ANGLES, R, walls, circles), ANGLES, R)
    return planner


WALLS = np.vstack([box(-2.0, -1.5, 2.5, 1.5), [[0.4, -0.3, 0.4, 0.6]], [[-1.0, 0.8, 0.2, 0.8]]])
POSES = [[0.0, 0.0, 0.0], [0.3, -0.8, 1.0], [-0.9, 0.2, 2.5], [1.2, 0.9, -2.0], [1.8, -1.0, 0.5]]


def test_wall_distance_kept_up_to_date_equals_a_fresh_transform():
    planner = _scanned(POSES[:2], WALLS)
    planner._wall_distance()  # from now on add_scan lowers it where new walls appear
    grew = 0
    for pose in POSES[2:] + [[0.1, 0.1, -1.5], [-0.2, -0.3, 3.0], [4.0, 3.0, 0.5]]:
        pose = np.asarray(pose, float)
        shape = planner.shape
        planner.add_scan(pose, cast(pose, ANGLES, R, WALLS), ANGLES, R)
        grew += planner.shape != shape  # kept across the growth too (new cells: no wall)
        kept = planner._wall_dist.copy()
        fresh = np.minimum(ndimage.distance_transform_edt(~planner.walls), planner._cap_cells())
        np.testing.assert_array_equal(kept, fresh)
    assert grew


@pytest.mark.parametrize("k", range(len(POSES)))
def test_plan_clearance_equals_clearance_where_plans_read_it(k):
    planner = _scanned(POSES, WALLS)
    rng = np.random.default_rng(k)
    pose = np.asarray(POSES[k], float)
    ranges = cast(pose, ANGLES, R, WALLS)
    hit = ranges < R - P.max_range_tol
    a = pose[2] + ANGLES[hit]
    hits = pose[:2] + ranges[hit, None] * np.column_stack([np.cos(a), np.sin(a)])
    hits = hits + rng.normal(0.0, 0.02, hits.shape)  # the current scan: not on the walls
    lms = rng.uniform([-2.0, -1.5], [2.5, 1.5], (6, 2))
    radii = None if k % 2 else rng.uniform(0.03, 0.1, 6)
    ny, nx = planner.shape
    win = (slice(3, ny - 2), slice(1, nx - 4))
    fast = planner._plan_clearance(lms, radii, hits, win)
    full = planner.clearance(lms, radii, hits, window=win)
    # equal below the distance beyond which a plan tells no difference (walls outside the
    # window are that far from the known cells), and past it on both sides
    cap = (planner._cap_cells() - 0.5) * planner.resolution
    known = planner.known[win]
    np.testing.assert_array_equal(np.minimum(fast, cap)[known], np.minimum(full, cap)[known])
    assert np.all(fast[known] <= full[known])


def test_plans_equal_with_and_without_the_kept_wall_distance():
    planner = _scanned(POSES, WALLS)
    fresh = _scanned(POSES, WALLS)
    planner._wall_distance()
    frontiers = np.array([[2.2, 1.2], [-1.8, -1.2], [0.6, 0.2], [1.5, -1.3]])
    lms = np.array([[0.8, 0.4], [-0.5, -0.6]])
    for pose in POSES:
        pose = np.asarray(pose, float)
        planner.add_scan(pose, cast(pose, ANGLES, R, WALLS), ANGLES, R)
        fresh.add_scan(pose, cast(pose, ANGLES, R, WALLS), ANGLES, R)
        a = planner.plan(pose, frontiers, lms)
        fresh._wall_dist = None  # recomputed from the walls
        b = fresh.plan(pose, frontiers, lms)
        np.testing.assert_array_equal(a.distances, b.distances)
        for pa, pb in zip(a.paths, b.paths, strict=True):
            assert (pa is None and pb is None) or np.array_equal(pa, pb)


def test_paths_traced_on_demand_equal_the_eager_ones():
    planner = _scanned(POSES, WALLS)
    frontiers = np.array([[2.2, 1.2], [-1.8, -1.2], [0.6, 0.2], [9.0, 9.0]])
    eager = planner.plan(POSES[0], frontiers, np.zeros((0, 2)))
    lazy = planner.plan(POSES[0], frontiers, np.zeros((0, 2)), want=())
    assert all(p is None for p in lazy.paths)
    for i, path in enumerate(eager.paths):
        if path is None:
            assert lazy.path(i) is None
        else:
            np.testing.assert_array_equal(lazy.path(i), path)
    assert eager.path(3) is None  # outside the map: no path


def _lookahead_plain(path, position, lookahead):
    """The look-ahead of the polyline, written out with the plain numpy calls."""
    q = np.asarray(position, dtype=np.float64)[:2]
    if path.shape[0] == 1:
        return path[0].copy(), float(np.hypot(*(path[0] - q)))
    a = path[:-1]
    seg = path[1:] - a
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(seg_len > 0, np.einsum("ij,ij->i", q - a, seg) / seg_len**2, 0.0)
    t = np.clip(t, 0.0, 1.0)
    proj = a + t[:, None] * seg
    off = np.hypot(*(proj - q).T)
    i = int(np.argmin(off))
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    s_here = cum[i] + t[i] * seg_len[i]
    total = cum[-1]
    remaining = float(off[i] + (total - s_here))
    s_target = min(s_here + lookahead, total)
    j = int(np.clip(np.searchsorted(cum, s_target, side="right") - 1, 0, len(seg_len) - 1))
    if seg_len[j] > 0:
        u = (s_target - cum[j]) / seg_len[j]
        point = a[j] + min(max(u, 0.0), 1.0) * seg[j]
    else:
        point = path[j + 1].copy()
    return point, remaining


@pytest.mark.parametrize("seed", range(6))
def test_path_geometry_lookahead_equals_the_plain_one(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 30))
    path = np.cumsum(np.round(rng.normal(0.0, 1.0, (n, 2))) * 0.05, axis=0)  # grid steps
    if seed % 2 and n > 2:
        path[2] = path[1]  # a zero-length segment
    geom = PathGeometry(path)
    for _ in range(40):
        q = path[int(rng.integers(n))] + rng.normal(0.0, 0.1, 2)
        la = float(rng.uniform(0.0, 0.8))
        p1, r1 = geom.lookahead(q, la)
        p2, r2 = _lookahead_plain(path, q, la)
        p3, r3 = lookahead_point(path, q, la)
        np.testing.assert_array_equal(p1, p2)
        np.testing.assert_array_equal(p3, p2)
        assert r1 == r2 == r3


def test_wrap_scalar_is_wrap_angle_bit_for_bit():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-40.0, 40.0, 20000), [0.0, -0.0, np.pi, -np.pi, 2 * np.pi]])
    ref = wrap_angle(x)
    out = np.array([wrap_scalar(v) for v in x.tolist()])
    np.testing.assert_array_equal(out, ref)
    np.testing.assert_array_equal(np.signbit(out), np.signbit(ref))
    # and wrapping twice changes nothing, so validated angles can be reused as they are
    np.testing.assert_array_equal(wrap_angle(ref), ref)


def _near_obstacle_plain(planner, points, distance):
    """near_obstacle's wall test, one point at a time."""
    h = planner.resolution
    ny, nx = planner.shape
    walls = planner.walls
    out = np.zeros(len(points), dtype=bool)
    k = int(math.ceil(distance / h)) + 1
    cells = np.floor((points - planner.origin) / h).astype(np.int64)
    xs, ys = planner.cell_centres()
    for i in range(len(points)):
        cx, cy = int(cells[i, 0]), int(cells[i, 1])
        ra, rb = max(cy - k, 0), min(cy + k + 1, ny)
        ca, cb = max(cx - k, 0), min(cx + k + 1, nx)
        if ra >= rb or ca >= cb:
            continue
        jr, jc = np.nonzero(walls[ra:rb, ca:cb])
        dx = np.maximum(np.abs(xs[ca + jc] - points[i, 0]) - 0.5 * h, 0.0)
        dy = np.maximum(np.abs(ys[ra + jr] - points[i, 1]) - 0.5 * h, 0.0)
        out[i] = bool(np.any(np.hypot(dx, dy) <= distance))
    return out


def test_near_obstacle_equals_the_point_by_point_test():
    planner = _scanned(POSES, WALLS)
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.uniform([-2.5, -2.0], [3.0, 2.0], (300, 2)), [[40.0, 40.0]]])
    for distance in (0.02, 0.1, 0.3):
        np.testing.assert_array_equal(
            planner.near_obstacle(pts, distance), _near_obstacle_plain(planner, pts, distance)
        )


@pytest.mark.parametrize("fov", [math.pi, 1.5 * math.pi, 2 * math.pi - 2 * math.pi / 360, 0.5])
def test_add_scan_marks_the_cells_the_plain_coverage_test_marks(fov):
    from acslam_gym.explore.frontiers import _covered_core

    n = 181 if fov < 6 else 360
    angles = default_scan_angles(n, fov)
    rng = np.random.default_rng(int(fov * 100))
    for _ in range(4):
        pose = np.array([rng.uniform(-1, 1.5), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi)])
        ranges = np.minimum(cast(pose, angles, R, WALLS), R)
        planner = GridPlanner(P)
        planner.add_scan(pose, ranges, angles, R)
        # the plain test: every cell of the scan's box through _covered_core
        h = planner.resolution
        reach = R + h
        c0 = np.floor((pose[:2] - reach - planner.origin) / h).astype(int)
        c1 = np.floor((pose[:2] + reach - planner.origin) / h).astype(int)
        ny, nx = planner.shape
        x0, y0 = max(c0[0], 0), max(c0[1], 0)
        x1, y1 = min(c1[0] + 1, nx), min(c1[1] + 1, ny)
        xs, ys = planner.cell_centres()
        X, Y = np.meshgrid(xs[x0:x1], ys[y0:y1])
        pts = np.column_stack([X.ravel(), Y.ravel()])
        order = np.argsort(angles, kind="stable")
        ref = _covered_core(pts, pose[None, :], ranges[None, order], angles[order], 0.0)[0]
        known = np.zeros(planner.shape, dtype=bool)
        known[y0:y1, x0:x1] = ref.reshape(X.shape)
        np.testing.assert_array_equal(planner.known, known)
        assert known.any()


@pytest.mark.parametrize("k", range(len(POSES)))
def test_bounded_search_finds_what_the_whole_search_finds(k):
    # planner_search_radius: the cheapest frontier (with room for the turn cost) and an
    # asked-for path come out as the search over the whole known area gives them (to the
    # rounding of the cell centres, which a smaller window places from its own corner)
    import dataclasses

    whole = _scanned(POSES, WALLS)
    rng = np.random.default_rng(k)
    frontiers = rng.uniform([-1.9, -1.4], [2.4, 1.4], (8, 2))
    # off the cell boundaries: the robot's cell is then the same from every window
    pose = np.asarray(POSES[k], float) + [0.0123, 0.0071, 0.0]
    ref = whole.plan(pose, frontiers, np.zeros((0, 2)))
    for radius, turn_cost in ((0.2, 0.0), (0.5, 0.3), (1.0, 0.0)):
        bounded = GridPlanner(dataclasses.replace(
            P, planner_search_radius=radius, turn_cost=turn_cost))
        bounded._known, bounded._wall = whole._known, whole._wall
        bounded._origin = whole._origin
        plan = bounded.plan(pose, frontiers, np.zeros((0, 2)), want=())
        d, d_ref = plan.distances, ref.distances
        rel = frontiers - pose[:2]
        turn = turn_cost * np.abs(wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2]))
        if np.isfinite(d_ref).any():
            key_ref = d_ref + turn  # the goal order of GoalChoice
            best = float(np.min(key_ref))
            assert int(np.argmin(d + turn)) == int(np.argmin(key_ref))
            assert float(np.min(d + turn)) == pytest.approx(best, rel=1e-12)
            # every frontier within the bound it stopped at is exact, the others inf
            near = d_ref <= best
            np.testing.assert_allclose(d[near], d_ref[near], rtol=1e-12)
            assert np.all(np.isinf(d[~np.isfinite(d_ref)]))
        for i in np.flatnonzero(np.isfinite(d_ref))[:3]:
            one = bounded.plan(pose, frontiers, np.zeros((0, 2)), want=[int(i)])
            assert one.distances[i] == pytest.approx(d_ref[i], rel=1e-12)
            assert one.paths[i] is not None
