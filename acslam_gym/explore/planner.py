"""Extension to Section 5: a grid planner over the known free space, to escape the local
minima of the potential field (Eq. 17-22).

The paper drives the robot with the potential field alone; this project detects and recovers
from its local minima (docs/paper-reading.md#potential-field). Stalling and giving the goal
up (the core's stall rule) loses the frontiers behind every post next to a wall and every
narrow passage of a dense map. :class:`GridPlanner` keeps what the robot knows as a grid
in the SLAM frame:

* *known free* cells: centres inside a scan of a frontier update (the test of Fig. 7 with
  no margin), the same scans as the known-area memory of :class:`.FrontierMap`;
* *wall* cells: the hit points of those scans that are not on an estimated landmark;
* the estimated landmarks (the SLAM map), given at planning time.

A cell is *traversable* when it is known free and its clearance (distance to the nearest
wall hit, or to the nearest landmark centre minus ``landmark_radius``) is at least
``robot_radius + planner_margin``. Traversable cells within ``planner_start_radius`` of the
robot are also allowed if their clearance is positive (the robot itself may stand closer to
a wall than the hard clearance). Costs: a step of length ``l`` between neighbouring cells
costs ``l * (1 + planner_clearance_cost * max(0, 1 - (c - c_hard) / planner_soft_clearance))``
with ``c`` the mean clearance of the two cells and ``c_hard`` the hard clearance, so paths
keep away from obstacles where they can.

One Dijkstra search (``scipy.sparse.csgraph``) from the robot's cell gives the path cost
to every frontier at once: a frontier's distance is the smallest ``path + straight line``
over the traversable cells within ``planner_goal_radius`` of it (frontiers lie just outside
the known area, at the end of a free beam), infinite if there is none. The core then takes
the frontier with the cheapest path as its goal (Section 5's "nearest" frontier, measured
along the way there) and steers the attraction of Eq. 17-18 towards a look-ahead point on
the path (:func:`lookahead_point`); with a straight, unobstructed way to the goal this is
the paper's field exactly.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix, dia_matrix
from scipy.sparse.csgraph import dijkstra

from ..angles import wrap_angle
from ..coverage import _HALF_DIAG, _NEAR_CELLS, _disc_offsets
from .frontiers import _covered_core
from .params import ExploreParams

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Extra cells kept around the known area when the grid grows.
_GROW_PAD_M = 1.0
#: 4 of the 8 neighbour offsets (row, col); the graph is undirected.
_NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1))


@dataclass(frozen=True)
class Plan:
    """The outcome of one :meth:`GridPlanner.plan`.

    Attributes:
        distances: (N,) path cost (m) from the robot's cell to each frontier, ``inf`` if
            none: the path length with each step weighted by its clearance cost (see the
            module docstring), so it equals the length where the path keeps
            ``planner_soft_clearance`` away from obstacles and is larger near them.
        paths: per frontier, its (P, 2) waypoints from the robot's position to the frontier
            (the robot's position first, the frontier last) or None if unreachable. Only
            computed for the frontiers asked for in ``plan(..., want=...)``; others None.
            :meth:`path` traces any frontier's path on demand (``want=()`` plans without
            tracing one, for callers that need the distances and at most a few paths).
    """

    distances: FloatArray
    paths: tuple[FloatArray | None, ...]
    _tree: _Tree | None = field(default=None, repr=False, compare=False)

    def path(self, i: int) -> FloatArray | None:
        """The (P, 2) path to frontier ``i``, traced on demand if ``want`` left it out;
        None if the frontier has no path."""
        i = int(i)
        if self.paths[i] is not None or self._tree is None:
            return self.paths[i]
        return self._tree.path(i)


@dataclass(frozen=True)
class _Tree:
    """The shortest-path tree of one search, to trace paths on demand."""

    pred: NDArray[np.int32]  # predecessor of each cell of the searched box, -9999 if none
    best: IntArray  # (N,) the searched-box cell each frontier's path ends in, -1 if none
    start: int  # the robot's cell in the searched box
    xs: FloatArray  # cell-centre x of the searched box's columns
    ys: FloatArray  # cell-centre y of its rows
    position: FloatArray  # (2,) the robot's position
    frontiers: FloatArray  # (N, 2)
    free: NDArray[np.bool_] | None = None  # traversable cells of the box (smoothing)
    clear: FloatArray | None = None  # their clearance (m)
    smooth_clearance: float = 0.0  # clearance (m) a shortcut keeps (see shortcut_path)

    def path(self, i: int) -> FloatArray | None:
        """Robot position, cell centres along the tree (shortcut by :func:`shortcut_path`
        when the tree holds the box's ``free`` cells), frontier ``i``; None if
        unreachable."""
        if not 0 <= i < self.best.shape[0] or self.best[i] < 0:
            return None
        pred = self.pred
        s = self.start
        chain = [int(self.best[i])]
        while chain[-1] != s:
            prev = int(pred[chain[-1]])
            if prev < 0:
                break
            chain.append(prev)
        chain.reverse()
        cr, cc = np.divmod(np.asarray(chain, dtype=np.int64), self.xs.shape[0])
        if self.free is not None and len(chain) > 2:
            keep = shortcut_path(cr, cc, self.free, self.clear, self.smooth_clearance)
            cr, cc = cr[keep], cc[keep]
        pts = np.empty((cr.shape[0] + 1, 2))
        pts[:-1, 0] = self.xs[cc]
        pts[:-1, 1] = self.ys[cr]
        pts[0] = self.position  # start exactly at the robot
        pts[-1] = self.frontiers[i]
        return pts


@njit(cache=True)
def _scan_candidates(
    off_x: NDArray[np.intp],
    off_y: NDArray[np.intp],
    dist: NDArray[np.float64],
    start: NDArray[np.intp],
    cx: int,
    cy: int,
    nx: int,
    ny: int,
    h: float,
    th: float,
    angles: FloatArray,
    ranges: FloatArray,
    out: NDArray[np.intp],
) -> int:
    """The grid cells (flat ``row * nx + col``, into ``out``; returns how many) that a scan
    from the robot's cell ``(cx, cy)`` with heading ``th``, sorted beam ``angles`` and their
    ``ranges`` may cover (:func:`.frontiers._covered_core`: nearer than the smaller range
    of the two beams bracketing the bearing): a superset, walked by bearing bin of the
    disc around the robot's cell (:func:`acslam_gym.coverage._disc_offsets`), each bin only
    as far as the longest range of the beams that can bracket a bearing in it (the robot
    anywhere in its cell: ``asin(HALF_DIAG / d)`` of bearing, ``HALF_DIAG`` cells of
    distance)."""
    n = angles.shape[0]
    n_bins = start.shape[0] - 1
    width = 2.0 * math.pi / n_bins
    far = 0.0
    for j in range(n):
        far = max(far, ranges[j])
    spacing = 0.0
    for j in range(1, n):
        spacing = max(spacing, angles[j] - angles[j - 1])
    lo_fov = angles[0] - spacing
    hi_fov = angles[n - 1] + spacing
    # a bearing of the field of view plus the largest slack must not wrap around
    slack = math.asin(_HALF_DIAG / _NEAR_CELLS) + 0.5 * width + 1e-6
    full = max(abs(lo_fov), abs(hi_fov)) + slack >= math.pi - width
    m = 0
    for b in range(n_bins):
        mid = ((-math.pi + (b + 0.5) * width - th + math.pi) % (2.0 * math.pi)) - math.pi
        for i in range(start[b], start[b + 1]):
            d = dist[i]
            if d > _NEAR_CELLS:
                s = math.asin(_HALF_DIAG / d) + 0.5 * width + 1e-6
                lo, hi = mid - s, mid + s
                if full:
                    top = far
                else:
                    if lo > hi_fov or hi < lo_fov:
                        break  # outside the field of view, and farther cells too
                    j0 = max(np.searchsorted(angles, lo - spacing) - 1, 0)
                    j1 = min(np.searchsorted(angles, hi + spacing) + 1, n - 1)
                    top = 0.0
                    for j in range(j0, j1 + 1):
                        top = max(top, ranges[j])
                if (d - _HALF_DIAG) * h >= top + 1e-9:
                    break  # beyond every beam that can bracket it, and farther cells too
            x = cx + off_x[i]
            y = cy + off_y[i]
            if 0 <= x < nx and 0 <= y < ny:
                out[m] = y * nx + x
                m += 1
    return m


@njit(cache=True)
def _segment_clear(
    r0: int, c0: int, r1: int, c1: int, free: NDArray[np.bool_], clear: FloatArray,
    need: float,
) -> bool:
    """True if every cell the straight segment between the centres of cells (r0, c0) and
    (r1, c1) passes (sampled every quarter cell) is traversable with clearance >= need."""
    dr, dc = r1 - r0, c1 - c0
    n = 4 * max(abs(dr), abs(dc))
    for k in range(n + 1):
        t = k / n if n > 0 else 0.0
        r = int(math.floor(r0 + 0.5 + t * dr))
        c = int(math.floor(c0 + 0.5 + t * dc))
        if not free[r, c] or clear[r, c] < need:
            return False
    return True


@njit(cache=True)
def _shortcut(
    rows: IntArray, cols: IntArray, free: NDArray[np.bool_], clear: FloatArray, keep_clear: float
) -> IntArray:
    n = rows.shape[0]
    out = np.empty(n, dtype=np.int64)
    out[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        j = i + 1
        low = min(clear[rows[i], cols[i]], clear[rows[j], cols[j]])
        while j + 1 < n:
            low = min(low, clear[rows[j + 1], cols[j + 1]])
            need = min(keep_clear, low)
            if not _segment_clear(rows[i], cols[i], rows[j + 1], cols[j + 1], free, clear, need):
                break
            j += 1
        out[m] = j
        m += 1
        i = j
    return out[:m]


def shortcut_path(
    rows: IntArray, cols: IntArray, free: NDArray[np.bool_], clear: FloatArray,
    keep_clear: float,
) -> IntArray:
    """Indices of the cells of a grid path (rows, cols) that a shortcut path keeps.

    Extension (``ExploreParams.path_smoothing``): greedy string pulling. From each kept
    cell the path goes straight to the farthest later cell it can see, where a straight
    segment is allowed when every cell it crosses is traversable and keeps a clearance of
    at least ``min(keep_clear, the smallest clearance of the grid path's cells it
    replaces)``: a shortcut is never nearer an obstacle than ``keep_clear`` unless the
    planned path already was. The 8-connected staircase becomes straight segments joined
    at corners (the controller's look-ahead point rounds them). First and last cell are
    kept. Cost: O(P * L) cell tests for P path cells and segments of L cells.
    """
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    cols = np.ascontiguousarray(cols, dtype=np.int64)
    return _shortcut(rows, cols, free, clear, float(keep_clear))


def _lower_to(dist: FloatArray, rows: IntArray, cols: IntArray, cap: int) -> None:
    """``dist = min(dist, distance to the cells (rows, cols))`` (in cells, as the EDT), on
    the box of those cells widened by ``cap``: farther cells are at least ``cap`` away."""
    ny, nx = dist.shape
    r0, r1 = max(int(rows.min()) - cap, 0), min(int(rows.max()) + cap + 1, ny)
    c0, c1 = max(int(cols.min()) - cap, 0), min(int(cols.max()) + cap + 1, nx)
    occ = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    occ[rows - r0, cols - c0] = True
    sub = dist[r0:r1, c0:c1]
    np.minimum(sub, ndimage.distance_transform_edt(~occ), out=sub)


def _search(
    free: NDArray[np.bool_], cost: FloatArray, h: float, start: tuple[int, int],
    limit: float = np.inf,
) -> tuple[FloatArray, NDArray[np.int32], int]:
    """Dijkstra over the 8-connected ``free`` cells (no corner cutting) from ``start``.

    A step of length ``l`` between neighbouring cells ``a`` and ``b`` costs
    ``l * 0.5 * (cost[a] + cost[b])``; cells farther than ``limit`` are not settled
    (``inf``). Returns ``dist`` (rows, cols), ``pred`` (flat cell indices, -9999 for none)
    and the start's flat index.
    """
    ny, nx = free.shape
    n = ny * nx
    if nx < 3:  # the diagonals below would coincide
        graph = _graph_coo(free, cost, h)
    else:
        # the upper triangle as 4 diagonals: weight of the edge from cell j - offset to j
        # at data[k, j] (scipy's DIA layout), zero where there is no edge
        data = np.zeros((4, ny, nx))
        straight, diagonal = h * 0.5, (h * math.sqrt(2.0)) * 0.5
        east = free[:, :-1] & free[:, 1:]
        south = free[:-1, :] & free[1:, :]
        block = south[:, :-1] & south[:, 1:]  # 2 x 2 free: both diagonals, no corner cut
        for k, (a, b, ok, step) in enumerate(
            (
                ((slice(None), slice(0, -1)), (slice(None), slice(1, None)), east, straight),
                ((slice(0, -1), slice(1, None)), (slice(1, None), slice(0, -1)), block, diagonal),
                ((slice(0, -1), slice(None)), (slice(1, None), slice(None)), south, straight),
                ((slice(0, -1), slice(0, -1)), (slice(1, None), slice(1, None)), block, diagonal),
            )
        ):
            w = data[k][b]  # stored at the edge's later cell b
            np.add(cost[a], cost[b], out=w)
            w *= step
            w *= ok
        graph = dia_matrix(
            (data.reshape(4, n), np.array([1, nx - 1, nx, nx + 1])), shape=(n, n)
        ).tocsr()  # rows sorted by column, explicit zeros dropped
    s = start[0] * nx + start[1]
    dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True,
                          limit=limit)
    return dist.reshape(ny, nx), pred, s


def _graph_coo(free: NDArray[np.bool_], cost: FloatArray, h: float):
    """The upper triangle of :func:`_search`'s graph, built edge list by edge list (CSR)."""
    ny, nx = free.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    wts: list[FloatArray] = []
    for dr, dc in _NEIGHBOURS:
        r0, r1 = max(0, -dr), ny - max(0, dr)
        c0, c1 = max(0, -dc), nx - max(0, dc)
        a = (slice(r0, r1), slice(c0, c1))
        b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        ok = free[a] & free[b]
        if dr and dc:  # no corner cutting
            ok &= free[r0 + dr : r1 + dr, c0:c1] & free[r0:r1, c0 + dc : c1 + dc]
        step = h * (math.sqrt(2.0) if dr and dc else 1.0)
        rows.append(idx[a][ok])
        cols.append(idx[b][ok])
        wts.append(step * 0.5 * (cost[a][ok] + cost[b][ok]))
    n = ny * nx
    return coo_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    ).tocsr()


class GridPlanner:
    """Known free space, wall hits and a Dijkstra planner on a growable grid (SLAM frame).

    Args:
        params: ``planner_*`` fields, ``robot_radius``, ``landmark_radius``,
            ``max_range_tol``, ``obstacle_margin``.
    """

    def __init__(self, params: ExploreParams | None = None) -> None:
        self.params = params if params is not None else ExploreParams()
        self.reset()

    # -------------------------------------------------------------- grid storage
    def reset(self) -> None:
        """Forget everything."""
        self._origin = np.zeros(2)  # world position of cell (0, 0)'s lower-left corner
        self._known = np.zeros((0, 0), dtype=bool)
        self._wall = np.zeros((0, 0), dtype=bool)
        self._n_scans = 0
        # distance (cells, as the EDT gives it) from each cell to the nearest wall cell,
        # capped at _cap_cells(); None until a plan needs it (and after the grid grew)
        self._wall_dist: FloatArray | None = None
        self._disc_cache: dict[tuple[tuple[int, int], bytes], FloatArray] = {}
        # rows and columns [r0, r1) x [c0, c1) holding every known cell (r0 = r1 if none);
        # None: recompute from the grid
        self._known_box: tuple[int, int, int, int] | None = None
        self._cand_buffer: NDArray[np.intp] | None = None

    @property
    def resolution(self) -> float:
        """Cell size (m)."""
        return self.params.planner_resolution

    @property
    def shape(self) -> tuple[int, int]:
        """(rows = y, cols = x) of the grid."""
        return self._known.shape  # type: ignore[return-value]

    @property
    def origin(self) -> FloatArray:
        """World (x, y) of the grid's lower-left corner."""
        return self._origin.copy()

    @property
    def known(self) -> NDArray[np.bool_]:
        """Known free cells (a copy), rows = y."""
        return self._known.copy()

    @property
    def walls(self) -> NDArray[np.bool_]:
        """Cells holding a wall hit (a copy), rows = y."""
        return self._wall.copy()

    @property
    def n_scans(self) -> int:
        """Scans added since the last reset."""
        return self._n_scans

    def cell_centres(self) -> tuple[FloatArray, FloatArray]:
        """World x (cols,) and y (rows,) of the cell centres."""
        h = self.resolution
        ny, nx = self.shape
        return (
            self._origin[0] + (np.arange(nx) + 0.5) * h,
            self._origin[1] + (np.arange(ny) + 0.5) * h,
        )

    def _ensure(self, lo: FloatArray, hi: FloatArray) -> None:
        """Grow the grid so that it holds the box ``lo``..``hi`` (world, m)."""
        h = self.resolution
        ny, nx = self.shape
        if nx and ny:
            cur_lo = self._origin
            cur_hi = self._origin + np.array([nx, ny]) * h
            if np.all(lo >= cur_lo) and np.all(hi <= cur_hi):
                return
            lo = np.minimum(lo, cur_lo)
            hi = np.maximum(hi, cur_hi)
        new_lo = np.floor((lo - _GROW_PAD_M) / h) * h
        new_hi = np.ceil((hi + _GROW_PAD_M) / h) * h
        new_nx, new_ny = (np.rint((new_hi - new_lo) / h)).astype(int)
        known = np.zeros((new_ny, new_nx), dtype=bool)
        wall = np.zeros((new_ny, new_nx), dtype=bool)
        ox = oy = 0
        if nx and ny:
            ox, oy = np.rint((self._origin - new_lo) / h).astype(int)
            known[oy : oy + ny, ox : ox + nx] = self._known
            wall[oy : oy + ny, ox : ox + nx] = self._wall
        dist = None
        cap = self._cap_cells()
        if self._wall_dist is not None and nx and ny and cap <= int(_GROW_PAD_M / h):
            # every wall cell lies at least _GROW_PAD_M inside the old grid (add_scan grows
            # it to the scan's reach plus that), so the new cells are all >= cap from walls
            dist = np.full((new_ny, new_nx), float(cap))
            dist[oy : oy + ny, ox : ox + nx] = self._wall_dist
        if self._known_box is not None and nx and ny and self._known_box[0] < self._known_box[1]:
            r0, r1, c0, c1 = self._known_box
            self._known_box = (r0 + oy, r1 + oy, c0 + ox, c1 + ox)
        else:
            self._known_box = None
        self._origin = new_lo
        self._known, self._wall = known, wall
        self._wall_dist = dist

    def _cell(self, xy: FloatArray) -> IntArray:
        """(..., 2) world points -> (..., 2) integer (col, row), not clipped."""
        return np.floor((np.asarray(xy) - self._origin) / self.resolution).astype(np.int64)

    # -------------------------------------------------------------- knowledge
    def add_scan(
        self, pose: FloatArray, ranges: FloatArray, angles: FloatArray, max_range: float
    ) -> None:
        """Mark the cells a scan covers as known free and its hit cells as walls.

        ``pose`` (3,) estimated, ``ranges`` (B,) clipped to ``max_range``, ``angles`` (B,)
        (already validated, e.g. by :meth:`.FrontierMap.update`).
        """
        prm = self.params
        h = self.resolution
        p = np.asarray(pose, dtype=np.float64)
        reach = float(max_range) + h
        self._ensure(p[:2] - reach, p[:2] + reach)
        ny, nx = self.shape
        order = np.argsort(angles, kind="stable")
        a_sorted = np.ascontiguousarray(angles[order], dtype=np.float64)
        r_sorted = np.ascontiguousarray(ranges[order], dtype=np.float64)
        # only cells the scan may cover go through the test (it is per cell): by bearing,
        # as far as the beams reach (a superset, so the cells marked are the test's)
        k = int(math.ceil(float(max_range) / h)) + 1
        off_x, off_y, dist, start = _disc_offsets(k, h, float(max_range))
        rc = self._cell(p[:2]).tolist()
        buf = self._cand_buffer
        if buf is None or buf.shape[0] < off_x.shape[0]:
            buf = self._cand_buffer = np.empty(off_x.shape[0], dtype=np.intp)
        m = _scan_candidates(off_x, off_y, dist, start, int(rc[0]), int(rc[1]), nx, ny, h,
                             float(p[2]), a_sorted, r_sorted, buf)
        rows, cols = np.divmod(buf[:m], nx)
        pts = np.column_stack([self._origin[0] + (cols + 0.5) * h,
                               self._origin[1] + (rows + 0.5) * h])
        cov = _covered_core(pts, p[None, :], r_sorted[None, :], a_sorted, 0.0)[0]
        rows, cols = rows[cov], cols[cov]
        self._known[rows, cols] = True
        if self._known_box is not None and rows.size:
            r0, r1, c0, c1 = self._known_box
            box = (int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1)
            if r0 < r1:  # grow the old box
                box = (min(r0, box[0]), max(r1, box[1]), min(c0, box[2]), max(c1, box[3]))
            self._known_box = box
        hit = ranges < float(max_range) - prm.max_range_tol
        if np.any(hit):
            a = p[2] + angles[hit]
            ends = p[:2] + ranges[hit, None] * np.column_stack([np.cos(a), np.sin(a)])
            cells = self._cell(ends)
            ok = (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] < ny)
            rows, cols = cells[ok, 1], cells[ok, 0]
            if self._wall_dist is not None:
                new = ~self._wall[rows, cols]
                if new.any():
                    _lower_to(self._wall_dist, rows[new], cols[new], self._cap_cells())
            self._wall[rows, cols] = True
        self._n_scans += 1

    def boundary_frontiers(self, min_size: float, clearance: float) -> FloatArray:
        """Frontiers on the grid boundary of the known free space (extension).

        A frontier cell is a known free cell with an unknown 4-neighbour (neither known
        free nor a wall hit) and at least ``clearance`` (m) from every wall hit; frontier
        cells are grouped 8-connected, groups shorter than ``min_size`` (m, counted in
        cells) are dropped, and each group gives one frontier: its cell nearest to the
        group's centroid (so the point lies on the boundary). Returns (F, 2) world points.
        """
        known, wall = self._known, self._wall
        if known.size == 0 or not known.any():
            return np.zeros((0, 2))
        h = self.resolution
        # frontier cells are known cells: work on the box of the known cells and one cell
        # around it (the labels keep their raster order, so the result is the whole grid's)
        r0, r1, c0, c1 = self._known_bounds()
        ny, nx = known.shape
        ra, rb, ca, cb = max(r0 - 1, 0), min(r1 + 1, ny), max(c0 - 1, 0), min(c1 + 1, nx)
        kn, wl = known[ra:rb, ca:cb], wall[ra:rb, ca:cb]
        unknown = np.pad(~kn & ~wl, 1, constant_values=True)
        nb = unknown[:-2, 1:-1] | unknown[2:, 1:-1] | unknown[1:-1, :-2] | unknown[1:-1, 2:]
        front = kn & ~wl & nb
        if clearance > 0 and wall.any():
            cap = self._cap_cells()
            if cap * h >= clearance:  # the kept wall distance tells clearance apart
                far = self._wall_distance()[ra:rb, ca:cb] * h >= clearance
            else:
                far = ndimage.distance_transform_edt(~wall)[ra:rb, ca:cb] * h >= clearance
            front &= far
        if not front.any():
            return np.zeros((0, 2))
        labels, n = ndimage.label(front, structure=np.ones((3, 3), dtype=bool))
        rows, cols = np.nonzero(front)  # raster order
        lab = labels[rows, cols]
        rows, cols = rows + ra, cols + ca  # the grid's cells (the centroids round as there)
        sizes = np.bincount(lab, minlength=n + 1)
        keep = np.flatnonzero(sizes * h >= min_size)
        keep = keep[keep > 0]
        if keep.size == 0:
            return np.zeros((0, 2))
        # each kept group's cell nearest to its centroid (first in raster order on ties)
        sel = np.isin(lab, keep)
        rows, cols, lab = rows[sel], cols[sel], lab[sel]
        cnt = sizes[lab].astype(np.float64)
        mr = np.bincount(lab, weights=rows, minlength=n + 1)[lab] / cnt
        mc = np.bincount(lab, weights=cols, minlength=n + 1)[lab] / cnt
        d2 = (rows - mr) ** 2 + (cols - mc) ** 2
        order = np.lexsort((d2, lab))  # stable: raster order among equal distances
        first = order[np.r_[True, lab[order][1:] != lab[order][:-1]]]
        r, c = rows[first], cols[first]
        out = np.column_stack([self._origin[0] + (c + 0.5) * h, self._origin[1] + (r + 0.5) * h])
        return out.astype(np.float64).reshape(-1, 2)

    def _landmark_discs(self, landmarks, radii, origin, ny: int, nx: int):
        """Yield (row0, col0, mask) of each landmark's disc (radius plus half a cell) on the
        (ny, nx) window whose corner is ``origin``; discs outside it are skipped."""
        h = self.resolution
        rad = self.params.landmark_radius if radii is None else radii
        rad = np.broadcast_to(np.asarray(rad, dtype=np.float64), (len(landmarks),))
        xs = origin[0] + (np.arange(nx) + 0.5) * h
        ys = origin[1] + (np.arange(ny) + 0.5) * h
        for (lx, ly), r in zip(np.asarray(landmarks).tolist(), rad.tolist(), strict=True):
            reach = r + 0.5 * h
            c0 = max(int(math.floor((lx - reach - origin[0]) / h)), 0)
            c1 = min(int(math.floor((lx + reach - origin[0]) / h)) + 1, nx)
            r0 = max(int(math.floor((ly - reach - origin[1]) / h)), 0)
            r1 = min(int(math.floor((ly + reach - origin[1]) / h)) + 1, ny)
            if c0 >= c1 or r0 >= r1:
                continue
            d2 = (ys[r0:r1, None] - ly) ** 2 + (xs[None, c0:c1] - lx) ** 2
            yield r0, c0, d2 <= reach**2

    def clearance(
        self,
        landmarks: FloatArray,
        radii: FloatArray | None,
        hits: FloatArray | None = None,
        window: tuple[slice, slice] | None = None,
    ) -> FloatArray:
        """Distance (m) from each cell centre to the nearest obstacle surface.

        Obstacles: the stored wall hits, the hit points ``hits`` (H, 2) of the current scan
        and the landmarks (discs of ``radii`` or ``landmark_radius``, rasterised). One
        Euclidean distance transform over ``window`` (rows, cols slices; default the whole
        grid); accurate to about half a cell. ``inf`` where there is no obstacle at all.
        """
        h = self.resolution
        if window is None:
            window = (slice(0, self.shape[0]), slice(0, self.shape[1]))
        rs, cs = window
        ny, nx = rs.stop - rs.start, cs.stop - cs.start
        occ = self._wall[rs, cs].copy()
        o = self._origin + np.array([cs.start, rs.start]) * h
        if hits is not None and len(hits):
            cells = np.floor((hits - o) / h).astype(np.int64)
            ok = (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] < ny)
            occ[cells[ok, 1], cells[ok, 0]] = True
        if len(landmarks):
            for r0, c0, disc in self._landmark_discs(landmarks, radii, o, ny, nx):
                occ[r0:r0 + disc.shape[0], c0:c0 + disc.shape[1]] |= disc
        if not occ.any():
            return np.full((ny, nx), np.inf)
        # distance between cell centres; an obstacle surface lies somewhere inside its cell
        return ndimage.distance_transform_edt(~occ) * h - 0.5 * h

    def _known_bounds(self) -> tuple[int, int, int, int]:
        """Rows and columns ``(r0, r1, c0, c1)`` of the box holding every known cell."""
        if self._known_box is None:
            rows = np.flatnonzero(self._known.any(axis=1))
            if rows.size:
                cols = np.flatnonzero(self._known.any(axis=0))
                self._known_box = (
                    int(rows[0]),
                    int(rows[-1]) + 1,
                    int(cols[0]),
                    int(cols[-1]) + 1,
                )
            else:
                self._known_box = (0, 0, 0, 0)
        return self._known_box

    def _cap_cells(self) -> int:
        """Distance (cells) beyond which :meth:`plan` no longer tells clearances apart.

        A cell whose clearance is at least ``robot_radius + planner_margin +
        planner_soft_clearance`` costs 1 and is traversable if known; a distance of
        ``_cap_cells()`` cells is a clearance of ``(cap - 0.5) h``, more than that. It is
        also one cell more than the padding of the planning window, so walls outside the
        window are at least that far from every cell the plan reads.
        """
        prm = self.params
        hard_soft = prm.robot_radius + prm.planner_margin + prm.planner_soft_clearance
        return int(math.ceil(hard_soft / self.resolution)) + 2

    def _wall_distance(self) -> FloatArray:
        """Distance (cells) to the nearest wall cell, capped at :meth:`_cap_cells`; kept up
        to date by :meth:`add_scan` (recomputed after the grid grew)."""
        if self._wall_dist is None or self._wall_dist.shape != self._wall.shape:
            cap = float(self._cap_cells())
            if self._wall.any():
                dist = ndimage.distance_transform_edt(~self._wall)
                np.minimum(dist, cap, out=dist)
            else:
                dist = np.full(self._wall.shape, cap)
            self._wall_dist = dist
        return self._wall_dist

    def _plan_clearance(
        self,
        landmarks: FloatArray,
        radii: FloatArray | None,
        hits: FloatArray | None,
        window: tuple[slice, slice],
    ) -> FloatArray:
        """:meth:`clearance` over ``window`` as far as :meth:`plan` can tell: equal where it
        is below ``(cap - 0.5) h`` (:meth:`_cap_cells`), at least that elsewhere.

        The walls' distance is kept between plans (:meth:`_wall_distance`); the current
        scan's hits that are not on a wall and the landmark discs only lower it near them.
        """
        h = self.resolution
        cap = self._cap_cells()
        rs, cs = window
        ny, nx = rs.stop - rs.start, cs.stop - cs.start
        dist = self._wall_distance()[rs, cs].copy()
        o = self._origin + np.array([cs.start, rs.start]) * h
        if hits is not None and len(hits):
            cells = np.floor((hits - o) / h).astype(np.int64)
            ok = (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] < ny)
            rows, cols = cells[ok, 1], cells[ok, 0]
            new = ~self._wall[rows + rs.start, cols + cs.start]
            if new.any():
                _lower_to(dist, rows[new], cols[new], cap)
        if len(landmarks):  # the discs of clearance(), rasterised the same way
            for r0, c0, disc in self._landmark_discs(landmarks, radii, o, ny, nx):
                if disc.any():
                    self._lower_by_disc(dist, disc, r0, c0, cap)
        dist *= h
        dist -= 0.5 * h
        return dist

    def _lower_by_disc(
        self, dist: FloatArray, disc: NDArray[np.bool_], r0: int, c0: int, cap: int
    ) -> None:
        """``dist = min(dist, distance to the disc cells)`` around a disc whose box starts at
        cell (r0, c0); the distances around each disc shape are computed once."""
        key = (disc.shape, disc.tobytes())
        patch = self._disc_cache.get(key)
        if patch is None:
            occ = np.zeros((disc.shape[0] + 2 * cap, disc.shape[1] + 2 * cap), dtype=bool)
            occ[cap : cap + disc.shape[0], cap : cap + disc.shape[1]] = disc
            patch = ndimage.distance_transform_edt(~occ)
            if len(self._disc_cache) >= 256:
                self._disc_cache.clear()
            self._disc_cache[key] = patch
        ny, nx = dist.shape
        top, left = r0 - cap, c0 - cap
        a, b = max(top, 0), min(top + patch.shape[0], ny)
        c, d = max(left, 0), min(left + patch.shape[1], nx)
        sub = dist[a:b, c:d]
        np.minimum(sub, patch[a - top : b - top, c - left : d - left], out=sub)

    def near_obstacle(
        self,
        points: FloatArray,
        distance: float,
        landmarks: FloatArray | None = None,
        radii: FloatArray | None = None,
    ) -> NDArray[np.bool_]:
        """(N,) whether each point lies within ``distance`` (m) of a stored wall hit (any
        point of its cell) or of a landmark's surface."""
        n = int(points.shape[0])
        out = np.zeros(n, dtype=bool)
        if n == 0:
            return out
        h = self.resolution
        ny, nx = self.shape
        if nx and ny and self._wall.any():
            k = int(math.ceil(distance / h)) + 1
            cells = self._cell(points)
            xs, ys = self.cell_centres()
            # every point's (2k + 1)^2 cells around its own cell, at once
            off = np.arange(-k, k + 1)
            rr = cells[:, 1, None, None] + off[None, :, None]  # (N, W, 1)
            cc = cells[:, 0, None, None] + off[None, None, :]  # (N, 1, W)
            inside = (rr >= 0) & (rr < ny) & (cc >= 0) & (cc < nx)
            rr_c, cc_c = np.clip(rr, 0, ny - 1), np.clip(cc, 0, nx - 1)
            wall = inside & self._wall[rr_c, cc_c]
            if wall.any():
                # nearest point of each wall cell (a box of side h) to the query point
                dx = np.maximum(np.abs(xs[cc_c] - points[:, 0, None, None]) - 0.5 * h, 0.0)
                dy = np.maximum(np.abs(ys[rr_c] - points[:, 1, None, None]) - 0.5 * h, 0.0)
                out = (wall & (np.hypot(dx, dy) <= distance)).reshape(n, -1).any(axis=1)
        if landmarks is not None and len(landmarks):
            rad = self.params.landmark_radius if radii is None else np.asarray(radii)
            d = np.hypot(*(points[:, None, :] - landmarks[None, :, :]).transpose(2, 0, 1))
            out |= np.any(d - rad <= distance, axis=1)
        return out

    # -------------------------------------------------------------- planning
    def plan(
        self,
        pose: ArrayLike,
        frontiers: FloatArray,
        landmarks: FloatArray,
        radii: FloatArray | None = None,
        hits: FloatArray | None = None,
        want: ArrayLike | None = None,
    ) -> Plan:
        """Cheapest paths from the robot to every frontier (see the module docstring).

        Args:
            pose: (3,) estimated pose; only (x, y) is used.
            frontiers: (N, 2) kept frontiers.
            landmarks: (K, 2) estimated landmarks (after merging), ``radii`` optional (K,).
            hits: (H, 2) hit points of the current scan (not on a landmark).
            want: indices of the frontiers whose paths are traced into ``Plan.paths``;
                default all reachable (``Plan.path(i)`` traces the others on demand).

        Returns:
            :class:`Plan`.
        """
        prm = self.params
        full_pose = np.asarray(pose, dtype=np.float64).ravel()
        p = full_pose[:2]
        n_f = int(frontiers.shape[0])
        if n_f == 0:
            return Plan(np.zeros(0), ())
        bound = float(prm.planner_search_radius)
        if bound <= 0:
            return self._plan(p, frontiers, landmarks, radii, hits, want, None)[0]
        # extension planner_search_radius: search outward only as far as needed
        rel = frontiers - p
        straight = np.hypot(rel[:, 0], rel[:, 1])
        # what the goal order adds to a path (GoalChoice: turn_cost per radian of bearing)
        if full_pose.shape[0] >= 3:
            bearing = np.abs(np.asarray(wrap_angle(np.arctan2(rel[:, 1], rel[:, 0])
                                                   - full_pose[2])))
            extra = prm.turn_cost * bearing.reshape(-1)
        else:
            extra = np.full(n_f, math.pi * prm.turn_cost)
        asked = None if want is None else np.asarray(want, dtype=np.int64).ravel()
        asked = None if asked is None or asked.size == 0 else asked[(asked >= 0) & (asked < n_f)]
        if asked is not None and asked.size:
            bound = max(bound, 1.5 * float(np.max(straight[asked])))
        else:
            bound = max(bound, 1.5 * float(np.min(straight + extra)))
        while True:
            plan, whole = self._plan(p, frontiers, landmarks, radii, hits, want, bound)
            d = plan.distances
            if whole:
                return plan
            if asked is not None and asked.size:
                if np.all(d[asked] <= bound):
                    return plan
            elif np.isfinite(d).any() and float(np.min(d + extra)) + 1e-9 <= bound:
                # every frontier not found costs more than `bound`: none can be cheaper
                return plan
            bound *= 2.0

    def _plan(
        self,
        p: FloatArray,
        frontiers: FloatArray,
        landmarks: FloatArray,
        radii: FloatArray | None,
        hits: FloatArray | None,
        want: ArrayLike | None,
        bound: float | None,
    ) -> tuple[Plan, bool]:
        """:meth:`plan` with the search limited to path cost ``bound`` (m; None: the whole
        known area); also returns whether the search covered everything the unlimited
        one would (then the plan is the unlimited one's)."""
        prm = self.params
        h = self.resolution
        n_f = int(frontiers.shape[0])
        lo = np.minimum(p, frontiers.min(axis=0)) - prm.planner_goal_radius
        hi = np.maximum(p, frontiers.max(axis=0)) + prm.planner_goal_radius
        self._ensure(lo, hi)
        # plan on the window holding the known cells, the robot and the frontiers
        gy, gx = self.shape
        kr0, kr1, kc0, kc1 = self._known_bounds()
        c_lo = self._cell(lo).tolist()
        c_hi = self._cell(hi).tolist()
        pad = int(math.ceil((prm.robot_radius + prm.planner_margin + prm.planner_soft_clearance)
                            / h)) + 1
        if kr0 < kr1:
            r_a, r_b = min(c_lo[1], kr0) - pad, max(c_hi[1], kr1 - 1) + pad + 1
            c_a, c_b = min(c_lo[0], kc0) - pad, max(c_hi[0], kc1 - 1) + pad + 1
        else:
            r_a, r_b = c_lo[1] - pad, c_hi[1] + pad + 1
            c_a, c_b = c_lo[0] - pad, c_hi[0] + pad + 1
        whole = True
        if bound is not None:
            # the cells within path cost `bound` lie within `bound` of the robot (a step
            # costs at least its length); the window keeps `pad` more for the clearance
            # and the goal radius around them
            pc = self._cell(p).tolist()
            kb = int(math.ceil((bound + prm.planner_goal_radius) / h)) + pad + 1
            lim = (pc[1] - kb, pc[1] + kb + 1, pc[0] - kb, pc[0] + kb + 1)
            whole = lim[0] <= r_a and lim[1] >= r_b and lim[2] <= c_a and lim[3] >= c_b
            r_a, r_b = max(r_a, lim[0]), min(r_b, lim[1])
            c_a, c_b = max(c_a, lim[2]), min(c_b, lim[3])
        win = (slice(max(r_a, 0), min(r_b, gy)), slice(max(c_a, 0), min(c_b, gx)))
        o = self._origin + np.array([win[1].start, win[0].start]) * h
        known = self._known[win]
        ny, nx = known.shape
        clear = self._plan_clearance(landmarks, radii, hits, win)
        hard = prm.robot_radius + prm.planner_margin
        xs = o[0] + (np.arange(nx) + 0.5) * h
        ys = o[1] + (np.arange(ny) + 0.5) * h
        free = known & (clear >= hard)
        # cells near the robot: traversable with any positive clearance (on a patch that
        # holds every cell within planner_start_radius and h of it)
        px, py = p.tolist()
        ox, oy = o.tolist()
        k0 = int(math.ceil(max(prm.planner_start_radius, h) / h)) + 1
        cx, cy = int(math.floor((px - ox) / h)), int(math.floor((py - oy) / h))
        ra, rb = max(cy - k0, 0), min(cy + k0 + 1, ny)
        ca, cb = max(cx - k0, 0), min(cx + k0 + 1, nx)
        if ra < rb and ca < cb:
            d_start = np.sqrt((ys[ra:rb, None] - p[1]) ** 2 + (xs[None, ca:cb] - p[0]) ** 2)
            near_start = (d_start <= prm.planner_start_radius) & (clear[ra:rb, ca:cb] > 0.0)
            free[ra:rb, ca:cb] |= near_start & (known[ra:rb, ca:cb] | (d_start <= h))
        sc = np.floor((p - o) / h).astype(np.int64).tolist()
        start = (min(max(sc[1], 0), ny - 1), min(max(sc[0], 0), nx - 1))
        free[start] = True
        # the search runs on the box of the free cells (the others have no edges)
        rows_free = np.flatnonzero(free.any(axis=1))
        cols_free = np.flatnonzero(free.any(axis=0))
        br, bc = int(rows_free[0]), int(cols_free[0])
        box = (slice(br, int(rows_free[-1]) + 1), slice(bc, int(cols_free[-1]) + 1))
        # cell costs (Eq.-free extension): 1 far from obstacles, up to 1 + w near them
        soft = max(prm.planner_soft_clearance, 1e-9)
        excess = np.clip((np.minimum(clear[box], 1e9) - hard) / soft, 0.0, 1.0)
        cost = 1.0 + prm.planner_clearance_cost * (1.0 - excess)
        dist_box, pred, s = _search(free[box], cost, h, (start[0] - br, start[1] - bc),
                                    limit=np.inf if whole else float(bound))
        by, bx = dist_box.shape
        # each frontier: best traversable cell within the goal radius, + straight line
        gr = prm.planner_goal_radius
        k = int(math.ceil(gr / h)) + 1
        fc = np.floor((frontiers - o) / h).astype(np.int64)
        off = np.arange(-k, k + 1)
        rr = fc[:, 1, None, None] + off[None, :, None]  # (N, W, 1)
        cc = fc[:, 0, None, None] + off[None, None, :]  # (N, 1, W)
        inside = (rr >= 0) & (rr < ny) & (cc >= 0) & (cc < nx)
        rr_c = np.clip(rr, 0, ny - 1)
        cc_c = np.clip(cc, 0, nx - 1)
        line = np.sqrt(
            (xs[cc_c] - frontiers[:, 0, None, None]) ** 2
            + (ys[rr_c] - frontiers[:, 1, None, None]) ** 2
        )
        # the search box's distances; cells outside it are not free (inf)
        rb, cb = rr_c - br, cc_c - bc
        in_box = (rb >= 0) & (rb < by) & (cb >= 0) & (cb < bx)
        d_cell = np.where(
            in_box, dist_box[np.clip(rb, 0, by - 1), np.clip(cb, 0, bx - 1)], np.inf
        )
        total = np.where(inside & (line <= gr), d_cell + line, np.inf)
        flat = total.reshape(n_f, -1)
        j = np.argmin(flat, axis=1)
        out = flat[np.arange(n_f), j]
        w = 2 * k + 1
        jr, jc = np.divmod(j, w)
        best_cell = np.where(
            np.isfinite(out),
            rb[np.arange(n_f), jr, 0] * bx + cb[np.arange(n_f), 0, jc],
            -1,
        )
        smooth = prm.path_smoothing
        tree = _Tree(
            pred, best_cell, s, xs[bc : bc + bx], ys[br : br + by], p.copy(), frontiers,
            free=free[box] if smooth else None,
            clear=np.ascontiguousarray(clear[box]) if smooth else None,
            smooth_clearance=hard + prm.path_smoothing_margin,
        )
        want_idx = np.flatnonzero(np.isfinite(out)) if want is None else np.asarray(want).ravel()
        paths: list[FloatArray | None] = [None] * n_f
        for i in want_idx:
            i = int(i)
            if 0 <= i < n_f:
                paths[i] = tree.path(i)
        return Plan(out, tuple(paths), tree), whole


def path_length(path: FloatArray) -> float:
    """Length (m) of a polyline (P, 2)."""
    if path.shape[0] < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def lookahead_point(path: FloatArray, position: ArrayLike, lookahead: float) -> tuple[
    FloatArray, float
]:
    """Pure-pursuit look-ahead on a polyline; returns ``(point (2,), remaining m)``.

    The robot's position is projected onto the nearest segment of ``path`` (P, 2); the
    look-ahead point is ``lookahead`` metres further along the path (the path's end if it
    is nearer). ``remaining`` is the distance from the position to its projection plus the
    path length from the projection to the end: the progress measure of the stall rule
    when a path is followed.
    """
    return PathGeometry(path).lookahead(position, lookahead)


class PathGeometry:
    """The segments of a polyline (P, 2), for repeated :func:`lookahead_point` queries.

    :meth:`lookahead` gives what :func:`lookahead_point` gives, without recomputing the
    segments on every control step. ``path`` must not change afterwards.
    """

    def __init__(self, path: FloatArray) -> None:
        self.path = path
        if path.shape[0] == 1:
            return
        a = path[:-1]
        seg = path[1:] - a
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._a, self._seg, self._seg_len = a, seg, seg_len
        self._seg_x, self._seg_y = seg[:, 0], seg[:, 1]
        self._len2 = seg_len**2
        self._all_long = bool((seg_len > 0).all())
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        self._cum = cum.tolist()
        self._lens = seg_len.tolist()
        self._total = cum[-1]

    def lookahead(self, position: ArrayLike, lookahead: float) -> tuple[FloatArray, float]:
        """``lookahead_point(path, position, lookahead)``."""
        q = np.asarray(position, dtype=np.float64)[:2]
        path = self.path
        if path.shape[0] == 1:
            return path[0].copy(), float(np.hypot(*(path[0] - q)))
        a, seg, seg_len = self._a, self._seg, self._seg_len
        qa = q - a
        dot = qa[:, 0] * self._seg_x + qa[:, 1] * self._seg_y
        if self._all_long:
            t = dot / self._len2
        else:
            with np.errstate(invalid="ignore", divide="ignore"):
                t = np.where(seg_len > 0, dot / self._len2, 0.0)
        t = t.clip(0.0, 1.0)
        proj = a + t[:, None] * seg
        proj -= q
        off = np.hypot(proj[:, 0], proj[:, 1])
        i = int(off.argmin())
        cum, lens = self._cum, self._lens
        s_here = cum[i] + float(t[i]) * lens[i]
        total = self._total
        remaining = float(off[i] + (total - s_here))
        s_target = min(s_here + lookahead, total)
        # np.searchsorted(cum, s_target, side="right") - 1, clipped to a segment
        j = min(max(bisect.bisect_right(cum, s_target) - 1, 0), len(lens) - 1)
        if lens[j] > 0:
            u = (s_target - cum[j]) / lens[j]
            point = a[j] + min(max(u, 0.0), 1.0) * seg[j]
        else:
            point = path[j + 1].copy()
        return point, remaining
