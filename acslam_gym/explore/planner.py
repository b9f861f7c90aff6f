"""Extension to Section 5: a grid planner over the known free space, to escape the local
minima of the potential field (Eq. 17-22).

The paper drives the robot with the potential field alone; PAPER-NOTES asks to detect and
recover from its local minima. Stalling and giving the goal up (the core's stall rule)
loses the frontiers behind every post next to a wall and every narrow passage of a dense
map. :class:`GridPlanner` keeps what the robot knows as a grid in the SLAM frame:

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

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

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
    """

    distances: FloatArray
    paths: tuple[FloatArray | None, ...]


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
        if nx and ny:
            ox, oy = np.rint((self._origin - new_lo) / h).astype(int)
            known[oy : oy + ny, ox : ox + nx] = self._known
            wall[oy : oy + ny, ox : ox + nx] = self._wall
        self._origin = new_lo
        self._known, self._wall = known, wall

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
        c0 = self._cell(p[:2] - reach)
        c1 = self._cell(p[:2] + reach)
        ny, nx = self.shape
        x0, y0 = max(c0[0], 0), max(c0[1], 0)
        x1, y1 = min(c1[0] + 1, nx), min(c1[1] + 1, ny)
        xs = self._origin[0] + (np.arange(x0, x1) + 0.5) * h
        ys = self._origin[1] + (np.arange(y0, y1) + 0.5) * h
        X, Y = np.meshgrid(xs, ys)
        pts = np.column_stack([X.ravel(), Y.ravel()])
        order = np.argsort(angles, kind="stable")
        cov = _covered_core(pts, p[None, :], ranges[None, order], angles[order], 0.0)[0]
        self._known[y0:y1, x0:x1] |= cov.reshape(X.shape)
        hit = ranges < float(max_range) - prm.max_range_tol
        if np.any(hit):
            a = p[2] + angles[hit]
            ends = p[:2] + ranges[hit, None] * np.column_stack([np.cos(a), np.sin(a)])
            cells = self._cell(ends)
            ok = (cells[:, 0] >= 0) & (cells[:, 1] >= 0) & (cells[:, 0] < nx) & (cells[:, 1] < ny)
            self._wall[cells[ok, 1], cells[ok, 0]] = True
        self._n_scans += 1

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
            rad = self.params.landmark_radius if radii is None else radii
            rad = np.broadcast_to(np.asarray(rad, dtype=np.float64), (len(landmarks),))
            xs = o[0] + (np.arange(nx) + 0.5) * h
            ys = o[1] + (np.arange(ny) + 0.5) * h
            for (lx, ly), r in zip(landmarks, rad, strict=True):
                reach = r + 0.5 * h
                c0 = max(int(math.floor((lx - reach - o[0]) / h)), 0)
                c1 = min(int(math.floor((lx + reach - o[0]) / h)) + 1, nx)
                r0 = max(int(math.floor((ly - reach - o[1]) / h)), 0)
                r1 = min(int(math.floor((ly + reach - o[1]) / h)) + 1, ny)
                if c0 >= c1 or r0 >= r1:
                    continue
                d2 = (ys[r0:r1, None] - ly) ** 2 + (xs[None, c0:c1] - lx) ** 2
                occ[r0:r1, c0:c1] |= d2 <= reach**2
        if not occ.any():
            return np.full((ny, nx), np.inf)
        # distance between cell centres; an obstacle surface lies somewhere inside its cell
        return ndimage.distance_transform_edt(~occ) * h - 0.5 * h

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
            for i in range(n):
                cx, cy = int(cells[i, 0]), int(cells[i, 1])
                ra, rb = max(cy - k, 0), min(cy + k + 1, ny)
                ca, cb = max(cx - k, 0), min(cx + k + 1, nx)
                if ra >= rb or ca >= cb:
                    continue
                sub = self._wall[ra:rb, ca:cb]
                if not sub.any():
                    continue
                jr, jc = np.nonzero(sub)
                # nearest point of each wall cell (a box of side h) to the query point
                dx = np.maximum(np.abs(xs[ca + jc] - points[i, 0]) - 0.5 * h, 0.0)
                dy = np.maximum(np.abs(ys[ra + jr] - points[i, 1]) - 0.5 * h, 0.0)
                out[i] = bool(np.any(np.hypot(dx, dy) <= distance))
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
            want: indices of the frontiers whose paths are wanted; default all reachable.

        Returns:
            :class:`Plan`.
        """
        prm = self.params
        h = self.resolution
        p = np.asarray(pose, dtype=np.float64)[:2]
        n_f = int(frontiers.shape[0])
        if n_f == 0:
            return Plan(np.zeros(0), ())
        lo = np.minimum(p, frontiers.min(axis=0)) - prm.planner_goal_radius
        hi = np.maximum(p, frontiers.max(axis=0)) + prm.planner_goal_radius
        self._ensure(lo, hi)
        # plan on the window holding the known cells, the robot and the frontiers
        gy, gx = self.shape
        rows_any = np.flatnonzero(self._known.any(axis=1))
        cols_any = np.flatnonzero(self._known.any(axis=0))
        c_lo = self._cell(lo)
        c_hi = self._cell(hi)
        pad = int(math.ceil((prm.robot_radius + prm.planner_margin + prm.planner_soft_clearance)
                            / h)) + 1
        r_a = min([int(c_lo[1])] + ([int(rows_any[0])] if rows_any.size else [])) - pad
        r_b = max([int(c_hi[1])] + ([int(rows_any[-1])] if rows_any.size else [])) + pad + 1
        c_a = min([int(c_lo[0])] + ([int(cols_any[0])] if cols_any.size else [])) - pad
        c_b = max([int(c_hi[0])] + ([int(cols_any[-1])] if cols_any.size else [])) + pad + 1
        win = (slice(max(r_a, 0), min(r_b, gy)), slice(max(c_a, 0), min(c_b, gx)))
        o = self._origin + np.array([win[1].start, win[0].start]) * h
        known = self._known[win]
        ny, nx = known.shape
        clear = self.clearance(landmarks, radii, hits, window=win)
        hard = prm.robot_radius + prm.planner_margin
        xs = o[0] + (np.arange(nx) + 0.5) * h
        ys = o[1] + (np.arange(ny) + 0.5) * h
        d_start = np.sqrt((ys[:, None] - p[1]) ** 2 + (xs[None, :] - p[0]) ** 2)
        free = known & (clear >= hard)
        near_start = (d_start <= prm.planner_start_radius) & (clear > 0.0)
        free |= near_start & (known | (d_start <= h))
        sc = np.floor((p - o) / h).astype(np.int64)
        start = (int(np.clip(sc[1], 0, ny - 1)), int(np.clip(sc[0], 0, nx - 1)))
        free[start] = True
        # cell costs (Eq.-free extension): 1 far from obstacles, up to 1 + w near them
        soft = max(prm.planner_soft_clearance, 1e-9)
        excess = np.clip((np.minimum(clear, 1e9) - hard) / soft, 0.0, 1.0)
        cost = 1.0 + prm.planner_clearance_cost * (1.0 - excess)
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
        graph = coo_matrix(
            (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        ).tocsr()
        s = int(idx[start])
        dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
        dist = dist.reshape(ny, nx)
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
        total = np.where(inside & (line <= gr), dist[rr_c, cc_c] + line, np.inf)
        flat = total.reshape(n_f, -1)
        j = np.argmin(flat, axis=1)
        out = flat[np.arange(n_f), j]
        w = 2 * k + 1
        jr, jc = np.divmod(j, w)
        best_cell = np.where(
            np.isfinite(out),
            idx[rr_c[np.arange(n_f), jr, 0], cc_c[np.arange(n_f), 0, jc]],
            -1,
        )
        want_idx = np.flatnonzero(np.isfinite(out)) if want is None else np.asarray(want).ravel()
        paths: list[FloatArray | None] = [None] * n_f
        for i in want_idx:
            i = int(i)
            if not (0 <= i < n_f) or best_cell[i] < 0:
                continue
            chain = [int(best_cell[i])]
            while chain[-1] != s:
                prev = int(pred[chain[-1]])
                if prev < 0:
                    break
                chain.append(prev)
            chain.reverse()
            cr, cc = np.divmod(np.asarray(chain, dtype=np.int64), nx)
            pts = np.column_stack([xs[cc], ys[cr]])
            pts[0] = p  # start exactly at the robot
            paths[i] = np.vstack([pts, frontiers[i][None, :]])
        return Plan(out, tuple(paths))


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
