"""Ground-truth coverage: the share of the reachable free space that the LRF has seen.

This is the standard exploration metric (and the env's reward). The free space is
rasterised at ``resolution``; cells inside landmarks or crossed by walls are blocked, and
only the free cells connected to the start are counted ("reachable free space").
A free cell is seen once its centre lies inside a scan: within the field of view, and no
farther than the beam that points at it (plus half a cell for beams that hit something).
:mod:`acslam_gym.sensor_reference` marks the same cells in plain numpy (the tests' oracle).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy import ndimage

from .maps.spec import MapSpec


def rasterise_obstacles(spec: MapSpec, resolution: float) -> NDArray[np.bool_]:
    """Blocked cells (rows = y, cols = x): cells crossed by a wall or inside a landmark."""
    w, h = spec.size
    nx, ny = int(np.ceil(w / resolution)), int(np.ceil(h / resolution))
    blocked = np.zeros((ny, nx), dtype=bool)
    for x0, y0, x1, y1 in spec.walls:
        n = max(2, int(np.ceil(np.hypot(x1 - x0, y1 - y0) / (0.25 * resolution))) + 1)
        t = np.linspace(0.0, 1.0, n)
        ix = np.clip(((x0 + t * (x1 - x0)) / resolution).astype(int), 0, nx - 1)
        iy = np.clip(((y0 + t * (y1 - y0)) / resolution).astype(int), 0, ny - 1)
        blocked[iy, ix] = True
    if len(spec.landmarks):
        xs = (np.arange(nx) + 0.5) * resolution
        ys = (np.arange(ny) + 0.5) * resolution
        for lx, ly, lr in spec.landmarks:
            c0, c1 = (
                max(0, int((lx - lr) / resolution) - 1),
                min(nx, int((lx + lr) / resolution) + 2),
            )
            r0, r1 = (
                max(0, int((ly - lr) / resolution) - 1),
                min(ny, int((ly + lr) / resolution) + 2),
            )
            gx, gy = np.meshgrid(xs[c0:c1], ys[r0:r1])
            blocked[r0:r1, c0:c1] |= np.hypot(gx - lx, gy - ly) <= lr
    return blocked


#: Most bearing bins of the precomputed disc of window cells (each ``2 pi / bins`` wide):
#: a disc of radius k cells gets the power of two nearest above its rim's ``2 pi k`` cells,
#: from 64 to this (:func:`disc_bins`), so a bin holds about one rim cell.
_BINS = 1024


def disc_bins(k: int) -> int:
    """Bearing bins of the disc of radius ``k`` cells (:func:`_disc_offsets`)."""
    return int(min(_BINS, max(64, 1 << math.ceil(math.log2(max(2.0 * math.pi * k, 1.0))))))
#: Cells nearer than this (cell units) to the robot's cell are tested without culling.
_NEAR_CELLS = 4.0
#: Largest offset (cell units) of the robot from its cell's centre: half the diagonal.
_HALF_DIAG = 0.5 * math.sqrt(2.0)
#: Angular (rad) and radial (cells) slack of the culling, far above the rounding of the
#: tests it guards.
_ANGLE_SLACK = 1e-6
_RANGE_SLACK = 1e-6


@functools.lru_cache(maxsize=8)
def _disc_offsets(
    k: int, res: float, max_range: float
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64], NDArray[np.intp]]:
    """The cells around the robot's cell that a scan can reach, by bearing bin and distance.

    Returns the cell offsets ``(ox, oy)`` (cells) from the robot's cell, their centre
    distances ``d`` (cells) and ``start`` (``bins + 1``,, ``bins = disc_bins(k)``): the
    cells of bin ``b`` (bearing of the offset in ``[-pi + b w, -pi + (b + 1) w)``,
    ``w = 2 pi / bins``) are
    ``start[b]:start[b + 1]``, nearest first. Read-only, shared by every grid with the same
    scanner.
    """
    oy, ox = np.mgrid[-k : k + 1, -k : k + 1]
    ox, oy = ox.ravel(), oy.ravel()
    dist = np.hypot(ox, oy)
    # a cell's centre is at most _HALF_DIAG cells nearer to the robot than to its cell's
    near = dist - _HALF_DIAG <= (max_range + 0.5 * res) / res + 1e-9
    ox, oy, dist = ox[near], oy[near], dist[near]
    bins = disc_bins(k)
    width = 2.0 * np.pi / bins
    b = np.floor((np.arctan2(oy, ox) + np.pi) / width).astype(np.intp) % bins
    order = np.lexsort((dist, b))
    ox, oy, dist, b = ox[order], oy[order], dist[order], b[order]
    start = np.searchsorted(b, np.arange(bins + 1)).astype(np.intp)
    out = (ox.astype(np.intp), oy.astype(np.intp), dist.astype(np.float64), start)
    for a in out:
        a.flags.writeable = False
    return out


@njit(cache=True)
def _seen_test(
    c: int,
    cx: NDArray[np.float64],
    cy: NDArray[np.float64],
    x: float,
    y: float,
    th: float,
    a0: float,
    da: float,
    half_fov: float,
    ranges: NDArray[np.float64],
    half_cell: float,
    max_range: float,
) -> bool:
    """Whether the scan from ``(x, y, th)`` covers the centre of cell ``c`` (Fig. 7 test):
    within the field of view (``|bearing| <= half_fov``) and no farther than the beam
    nearest its bearing sees: the beam's range plus half a cell, or ``max_range`` for a
    beam that hit nothing. Beam ``j`` points at ``a0 + j da`` in the robot frame."""
    dx = cx[c] - x
    dy = cy[c] - y
    bearing = (math.atan2(dy, dx) - th + math.pi) % (2.0 * math.pi) - math.pi
    j = np.rint((bearing - a0) / da)
    if not (0.0 <= j < ranges.shape[0]) or abs(bearing) > half_fov:
        return False
    r = ranges[int(j)]
    reach = max_range if r >= max_range else r + half_cell
    return math.hypot(dx, dy) <= reach


@njit(cache=True)
def mark_seen(
    flat: NDArray[np.intp],
    dist: NDArray[np.float64],
    start: NDArray[np.intp],
    near: NDArray[np.intp],
    base: int,
    res: float,
    cx: NDArray[np.float64],
    cy: NDArray[np.float64],
    x: float,
    y: float,
    th: float,
    a0: float,
    da: float,
    half_fov: float,
    ranges: NDArray[np.float64],
    half_cell: float,
    max_range: float,
    todo: NDArray[np.bool_],
    seen: NDArray[np.bool_],
) -> tuple[int, int]:
    """Mark seen the not yet seen (``todo``) cells ``base + flat[i]`` (flat indices into the
    padded grid, centres ``(cx, cy)``) that a scan from ``(x, y, th)`` covers
    (:func:`_seen_test`); returns ``(new, tested)``: the newly seen and the tested cells.

    The work follows the beams: the cells come by bearing bin (``start``, nearest first,
    centre distances ``dist`` in cells from the robot's cell, :func:`_disc_offsets`), and
    only the bins the field of view can reach are walked (after the cells within
    ``_NEAR_CELLS`` of the robot's cell, indices into the disc in ``near``), each as far as the
    farthest reach of the beams that can point into it. Both bounds allow for the robot
    being anywhere in its cell (``asin(HALF_DIAG / d)`` of bearing, ``HALF_DIAG`` cells of
    distance), so the cells marked are those of the test applied to every cell.
    """
    n_beams = ranges.shape[0]
    reach = np.empty(n_beams)
    far = 0.0
    for j in range(n_beams):
        r = ranges[j]
        reach[j] = max_range if r >= max_range else r + half_cell
        far = max(far, reach[j])
    n_bins = start.shape[0] - 1
    width = 2.0 * math.pi / n_bins
    slack = math.asin(min(1.0, _HALF_DIAG / _NEAR_CELLS)) + width + _ANGLE_SLACK
    # a field of view near a full turn: no culling by bearing (bins wrap around)
    full = half_fov + slack >= math.pi - width
    new = 0
    tested = 0
    # the cells next to the robot first, in every bin (their bearing is the least certain):
    # ``near`` lists them (the disc's cells within _NEAR_CELLS, in its order)
    for i in near:
        c = base + flat[i]
        if todo[c]:
            tested += 1
            if _seen_test(c, cx, cy, x, y, th, a0, da, half_fov, ranges, half_cell,
                          max_range):
                seen[c] = True
                todo[c] = False
                new += 1
    if full:
        b_lo, b_hi = 0, n_bins - 1
    else:
        b_lo = int(math.floor((th - half_fov - slack + math.pi) / width))
        b_hi = int(math.floor((th + half_fov + slack + math.pi) / width))
    for bb in range(b_lo, b_hi + 1):
        b = bb % n_bins
        # the bin's bearings relative to the heading
        mid = ((-math.pi + (b + 0.5) * width - th + math.pi) % (2.0 * math.pi)) - math.pi
        for i in range(start[b], start[b + 1]):
            c = base + flat[i]
            if not todo[c]:
                continue
            d = dist[i]
            if d > _NEAR_CELLS:
                s = math.asin(_HALF_DIAG / d) + 0.5 * width + _ANGLE_SLACK
                if full:
                    top = far
                else:
                    lo, hi = mid - s, mid + s
                    if lo > half_fov or hi < -half_fov:
                        break  # outside the field of view, and farther cells too
                    j0 = max(int(math.floor((lo - a0) / da)) - 1, 0)
                    j1 = min(int(math.ceil((hi - a0) / da)) + 1, n_beams - 1)
                    top = 0.0
                    for j in range(j0, j1 + 1):
                        top = max(top, reach[j])
                if (d - _HALF_DIAG) * res > top + _RANGE_SLACK:
                    break  # beyond every beam that can point here, and farther cells too
            elif d <= _NEAR_CELLS:
                continue  # tested above
            tested += 1
            if _seen_test(c, cx, cy, x, y, th, a0, da, half_fov, ranges, half_cell, max_range):
                seen[c] = True
                todo[c] = False
                new += 1
    return new, tested


@njit(cache=True)
def _mark_window(
    window: NDArray[np.intp],
    cx: NDArray[np.float64],
    cy: NDArray[np.float64],
    x: float,
    y: float,
    th: float,
    a0: float,
    da: float,
    half_fov: float,
    ranges: NDArray[np.float64],
    half_cell: float,
    max_range: float,
    todo: NDArray[np.bool_],
    seen: NDArray[np.bool_],
) -> tuple[int, int]:
    """:func:`mark_seen` over an explicit list of flat cell indices (no culling)."""
    new = 0
    tested = 0
    for c in window:
        if not todo[c]:
            continue
        tested += 1
        if _seen_test(c, cx, cy, x, y, th, a0, da, half_fov, ranges, half_cell, max_range):
            seen[c] = True
            todo[c] = False
            new += 1
    return new, tested


class CoverageGrid:
    """Seen / reachable cells of one map; ``update`` marks what a scan covers.

    ``seen`` and ``reachable`` are (rows = y, cols = x) boolean grids; treat them as read-only
    (``update`` keeps a flat "reachable and not yet seen" copy next to them).

    The grids live inside a border of ``pad`` cells, flattened, so a scan's window is a list
    of precomputed flat offsets from the robot's cell, with no bounds checks, that the
    compiled :func:`mark_seen` walks: the disc of cells within ``max_range`` plus half a
    cell, by bearing, of which it visits the bins in the field of view as far as their
    beams reach (the cost follows the scan, not the laser's range).
    :attr:`last_tested` is the number of cells the last :meth:`update` tested.
    """

    def __init__(
        self,
        spec: MapSpec,
        angles: NDArray[np.float64],
        max_range: float,
        resolution: float = 0.05,
        start: tuple[float, float] | None = None,
    ) -> None:
        if not (np.isfinite(resolution) and resolution > 0):
            raise ValueError(f"coverage resolution must be > 0 m, got {resolution!r}")
        self.resolution = float(resolution)
        self.max_range = float(max_range)
        self.angles = np.asarray(angles, dtype=np.float64)
        self._a0 = float(self.angles[0])
        self._da = float(self.angles[1] - self.angles[0])
        self._half_fov = 0.5 * float(self.angles[-1] - self.angles[0]) + 0.5 * abs(self._da)
        blocked = rasterise_obstacles(spec, self.resolution)
        self.shape = blocked.shape
        labels, _ = ndimage.label(~blocked)
        sx, sy = start if start is not None else spec.start_pose[:2]
        ix = min(max(int(sx / self.resolution), 0), self.shape[1] - 1)
        iy = min(max(int(sy / self.resolution), 0), self.shape[0] - 1)
        lab = labels[iy, ix]
        if lab == 0:  # start cell blocked (robot touching a wall): nearest free cell's region
            free = np.argwhere(labels > 0)
            k = np.argmin(np.hypot(free[:, 0] - iy, free[:, 1] - ix))
            lab = labels[tuple(free[k])]
        # the window: cells up to k away from the robot's cell
        self._k = k = int(np.ceil(self.max_range / self.resolution)) + 1
        self._pad = pad = k + 1
        ny, nx = self.shape
        self._row = nx + 2 * pad
        inner = (slice(pad, pad + ny), slice(pad, pad + nx))
        self._reachable_pad = np.zeros((ny + 2 * pad, nx + 2 * pad), dtype=bool)
        self._reachable_pad[inner] = labels == lab
        self._seen_pad = np.zeros_like(self._reachable_pad)
        self._todo_pad = self._reachable_pad.copy()  # reachable and not seen
        self.reachable = self._reachable_pad[inner]
        self.seen = self._seen_pad[inner]
        self._seen_flat = self._seen_pad.reshape(-1)
        self._todo_flat = self._todo_pad.reshape(-1)
        self.n_reachable = int(self.reachable.sum())
        self.n_seen = 0
        # cell centres of the padded grid, exactly as (index + 0.5) * resolution
        cols = np.arange(-pad, nx + pad)
        rows = np.arange(-pad, ny + pad)
        self._cx_flat = np.tile((cols + 0.5) * self.resolution, ny + 2 * pad)
        self._cy_flat = np.repeat((rows + 0.5) * self.resolution, nx + 2 * pad)
        ox, oy, self._disc_dist, self._disc_start = _disc_offsets(
            self._k, self.resolution, self.max_range)
        self._disc_flat = oy * self._row + ox
        self._disc_near = np.flatnonzero(self._disc_dist <= _NEAR_CELLS).astype(np.intp)
        self.last_tested = 0

    @property
    def fraction(self) -> float:
        """Seen share of the reachable free space, in [0, 1]."""
        return self.n_seen / self.n_reachable if self.n_reachable else 1.0

    @property
    def seen_area_m2(self) -> float:
        return self.n_seen * self.resolution**2

    def reset(self) -> None:
        self._seen_pad[:] = False
        self._todo_pad[:] = self._reachable_pad
        self.n_seen = 0

    def update(self, pose: NDArray[np.float64], ranges: NDArray[np.float64]) -> int:
        """Mark the cells a scan taken at ``pose`` covers; returns the newly seen cell count."""
        res = self.resolution
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        if not math.isfinite(th):  # no cell is in the field of view of an undefined heading
            return 0
        ix, iy = int(x / res), int(y / res)
        ny, nx = self.shape
        r = np.asarray(ranges, dtype=np.float64)
        if 0.0 <= x and 0.0 <= y and ix < nx and iy < ny:
            base = (iy + self._pad) * self._row + ix + self._pad
            new, tested = mark_seen(
                self._disc_flat, self._disc_dist, self._disc_start, self._disc_near, base,
                res,
                self._cx_flat, self._cy_flat, x, y, th, self._a0, self._da, self._half_fov,
                r, 0.5 * res, self.max_range, self._todo_flat, self._seen_flat)
        else:  # outside the grid: the plain window, bounds-checked
            new, tested = _mark_window(
                self._outside_window(ix, iy), self._cx_flat, self._cy_flat, x, y, th,
                self._a0, self._da, self._half_fov, r, 0.5 * res, self.max_range,
                self._todo_flat, self._seen_flat)
        self.last_tested = tested
        self.n_seen += new
        return new

    def update_many(self, poses: NDArray[np.float64], ranges: NDArray[np.float64]) -> int:
        """:meth:`update` with each scan ``(poses[k], ranges[k])``, (U, 3) and (U, B), in
        order; returns the newly seen cell count (a cell two scans cover counts once)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        ranges = np.asarray(ranges, dtype=np.float64).reshape(poses.shape[0], -1)
        return sum(self.update(p, r) for p, r in zip(poses, ranges, strict=True))

    def _outside_window(self, ix0: int, iy0: int) -> NDArray[np.intp]:
        """Flat padded indices of the in-grid cells up to ``k`` cells from (ix0, iy0)."""
        k = self._k
        ny, nx = self.shape
        iy, ix = np.mgrid[iy0 - k : iy0 + k + 1, ix0 - k : ix0 + k + 1]
        inside = (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
        return ((iy[inside] + self._pad) * self._row + ix[inside] + self._pad).astype(np.intp)
