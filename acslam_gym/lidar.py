"""The simulated laser range finder: vectorised ray casting against segments and circles.

The paper's LRF covers 180 degrees (0..180 deg of the scan, -90..+90 deg around the
heading) with 1.10 m range (110 px at 1 px = 1 cm, see docs/paper-reading.md#units-and-scale):
that is the default.

Performance notes (a scan is a few dozen numpy calls on (n_shapes, B) arrays, so the cost is
the number of calls, not the arithmetic):

* :class:`LidarScene` buckets a static map's walls and circles on a grid once, so a scan only
  looks at the shapes that can be within range of the robot's grid cell (no per-scan culling).
* :func:`_cast` puts every outer product (wall denominators, wall ``s`` numerators, circle
  projections) into one ``einsum`` and works in place on the result. ``einsum`` (not ``@``)
  is used on purpose: BLAS kernels fuse multiply-adds depending on the matrix size,
  ``einsum`` evaluates ``a0 * d0 + a1 * d1`` exactly like the written formula, so a scan is
  bit-for-bit the same whichever shapes are near (and the same as the formulas of the first
  implementation, one numpy operation per term).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class LidarParams:
    """Laser range finder geometry and noise.

    Attributes:
        n_beams: number of beams, evenly spaced over ``fov`` including both ends.
        fov: field of view in radians, centred on the heading.
        max_range: maximum range in metres; a beam that hits nothing reports this value.
        range_noise_var: variance (m^2) of zero-mean Gaussian noise on each hit range.
            docs/paper-reading.md#units-and-scale: 0.1 px^2 = 1e-5 m^2. Noisy ranges are
            clipped to [0, max_range].
    """

    n_beams: int = 181
    fov: float = np.pi
    max_range: float = 1.10
    range_noise_var: float = 1e-5

    def __post_init__(self) -> None:
        if int(self.n_beams) != self.n_beams or self.n_beams < 2:
            raise ValueError(f"n_beams must be an integer >= 2, got {self.n_beams!r}")
        if not (0 < self.fov <= 2 * np.pi):
            raise ValueError(f"fov must be in (0, 2*pi] rad, got {self.fov!r}")
        if not (np.isfinite(self.max_range) and self.max_range > 0):
            raise ValueError(
                f"max_range must be a positive number of metres, got {self.max_range!r}"
            )
        if not (np.isfinite(self.range_noise_var) and self.range_noise_var >= 0):
            raise ValueError(f"range_noise_var must be >= 0, got {self.range_noise_var!r}")

    @classmethod
    def paper(cls) -> LidarParams:
        """The paper's simulated LRF: 181 beams over 180 degrees, 1.10 m, 1e-5 m^2 noise."""
        return cls()

    @classmethod
    def noiseless(cls, **kw: float) -> LidarParams:
        """The paper preset with zero range noise (Case II)."""
        return cls(range_noise_var=0.0, **kw)

    @property
    def angles(self) -> FloatArray:
        """Beam angles in the robot frame (rad), from right (-fov/2) to left (+fov/2)."""
        return np.linspace(-self.fov / 2.0, self.fov / 2.0, int(self.n_beams))


class _Candidates:
    """The walls and circles one cast tests, with their per-shape constants laid out for
    :func:`_cast`, which only has to add the origin.

    :func:`_cast` multiplies one (2 nw + nc, 2) matrix by the beam directions (2, B). Its
    rows are ``[ey, -ex]`` per wall (origin-free, stored in ``rows``), ``o - c`` per circle
    and ``[-ay, ax] = [oy - y0, x0 - ox]`` per wall; the last two blocks are
    ``origin_base + (ox, oy, -ox)[origin_pick]``.
    """

    __slots__ = (
        "n_walls",
        "n_circles",
        "rows",
        "origin_base",
        "origin_pick",
        "wall_dir",
        "circle_r2",
        "wall_lut",
        "circle_lut",
    )

    def __init__(
        self,
        segments: FloatArray,
        circles: FloatArray,
        wall_ids: IntArray,
        circle_ids: IntArray,
    ) -> None:
        wall_ids = np.asarray(wall_ids, dtype=np.int64)
        circle_ids = np.asarray(circle_ids, dtype=np.int64)
        self.n_walls = nw = len(wall_ids)
        self.n_circles = nc = len(circle_ids)
        seg = segments[wall_ids]
        cir = circles[circle_ids]
        ex, ey = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
        self.rows = np.zeros((2 * nw + nc, 2))
        self.rows[:nw, 0] = ey
        self.rows[:nw, 1] = -ex
        # o - c = (-cx + ox, -cy + oy); [oy - y0, x0 - ox] = (-y0 + oy, x0 + (-ox))
        self.origin_base = np.concatenate([-cir[:, :2], np.column_stack([-seg[:, 1], seg[:, 0]])])
        self.origin_pick = np.array([[0, 1]] * nc + [[1, 2]] * nw, dtype=np.intp).reshape(-1, 2)
        self.wall_dir = np.column_stack([ex, ey])  # (nw, 2): [-ay, ax] * [ex, ey] sums to q x e
        self.circle_r2 = cir[:, 2] ** 2
        # the row of the hit (n_walls + n_circles = no hit) -> wall / circle index, -1 else
        self.wall_lut = np.concatenate([wall_ids, np.full(nc + 1, -1, dtype=np.int64)])
        self.circle_lut = np.concatenate(
            [np.full(nw, -1, dtype=np.int64), circle_ids, np.full(1, -1, dtype=np.int64)]
        )


def _as_shapes(segments: FloatArray, circles: FloatArray) -> tuple[FloatArray, FloatArray]:
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    cir = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    return seg, cir


def _near_shapes(
    origin: tuple[float, float],
    max_range: float,
    segments: FloatArray,
    circles: FloatArray,
) -> tuple[IntArray, IntArray]:
    """Indices of the walls within ``max_range`` of ``origin`` and of the circles whose
    surface is (the exact per-cast culling of the generic path)."""
    ox, oy = origin
    walls = np.zeros(0, dtype=np.int64)
    if len(segments):
        ax, ay = segments[:, 0] - ox, segments[:, 1] - oy
        ex, ey = segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1]
        len2 = ex * ex + ey * ey
        t = np.minimum(np.maximum(-(ax * ex + ay * ey) / np.where(len2 > 0, len2, 1.0), 0.0), 1.0)
        walls = np.flatnonzero((ax + t * ex) ** 2 + (ay + t * ey) ** 2 <= max_range * max_range)
    circ = np.zeros(0, dtype=np.int64)
    if len(circles):
        fx, fy = ox - circles[:, 0], oy - circles[:, 1]
        circ = np.flatnonzero(fx * fx + fy * fy <= (max_range + circles[:, 2]) ** 2)
    return walls, circ


def _cast(
    origin: tuple[float, float],
    dirs: FloatArray,
    max_range: float,
    cand: _Candidates,
) -> tuple[FloatArray, IntArray, IntArray]:
    """Cast the rays ``dirs`` (2, B) (rows dx, dy) from ``origin`` against ``cand``.

    Same formulas as pymunk's queries: for a wall ``o + t d = a + s e`` gives
    ``t = (q x e) / (d x e)``, ``s = (q x d) / (d x e)`` with ``q = a - o``, a hit needs
    ``0 <= s <= 1`` and ``t >= 0``; for a circle ``t = -b - sqrt(b^2 - c)`` with
    ``b = (o - c) . d``, ``c = |o - c|^2 - r^2``.
    """
    b = dirs.shape[1]
    nw, nc = cand.n_walls, cand.n_circles
    n = nw + nc
    if n == 0:
        return (
            np.full(b, float(max_range)),
            np.full(b, -1, dtype=np.int64),
            np.full(b, -1, dtype=np.int64),
        )
    ox, oy = origin
    rows = cand.rows.copy()  # the (2 nw + nc, 2) left factor of the one outer product
    shifted = rows[nw:]  # circles' o - c, then walls' [-ay, ax]
    np.add(cand.origin_base, np.array((ox, oy, -ox))[cand.origin_pick], out=shifted)
    if nw:
        qe = shifted[nc:] * cand.wall_dir
        cross_qe = qe[:, 0] + qe[:, 1]  # q x e = ax ey - ay ex, per wall
    if nc:
        ff = shifted[:nc] * shifted[:nc]
        c = ff[:, 0] + ff[:, 1]  # |o - c|^2 - r^2, per circle
        c -= cand.circle_r2
    p = np.einsum("ik,kj->ij", rows, dirs)  # (2 nw + nc, B): [d x e ; b ; q x d]
    hits = p[:n]  # becomes the hit distance of every candidate, inf where none
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if nw:
            inv = np.divide(1.0, p[:nw], out=p[:nw])  # +-inf for parallel beams
            s = np.multiply(p[n:], inv, out=p[n:])
            np.multiply(cross_qe[:, None], inv, out=hits[:nw])
            # 0 <= s <= 1  <=>  s (s - 1) <= 0; NaN s comes with an inf/NaN distance anyway
            out_of_segment = np.subtract(s, 1.0)
            out_of_segment *= s
            np.putmask(hits[:nw], out_of_segment > 0.0, np.nan)
        if nc:
            bb = p[nw:n]
            disc = bb * bb
            disc -= c[:, None]
            np.sqrt(disc, out=disc)  # NaN where the ray misses (disc < 0)
            bb += disc
            np.negative(bb, out=bb)  # -b - sqrt(disc): >= 0 iff the circle is ahead
            if min(c.tolist()) <= 0.0:  # origin inside a circle: the ray hits at once
                bb[c <= 0.0] = 0.0
        np.putmask(hits, ~(hits >= 0.0), np.inf)  # misses, behind the origin, NaN
    if n == 1:
        best = hits[0]
        j = np.zeros(b, dtype=np.intp)
    else:
        j = hits.argmin(axis=0)
        best = hits[j, np.arange(b)]
    none = best > max_range
    ranges = np.minimum(best, max_range)
    np.putmask(j, none, n)
    return ranges, cand.wall_lut[j], cand.circle_lut[j]


def raycast(
    origin: FloatArray,
    directions: FloatArray,
    max_range: float,
    segments: FloatArray,
    circles: FloatArray,
) -> tuple[FloatArray, IntArray, IntArray]:
    """Cast rays from ``origin`` along unit ``directions`` (B, 2).

    Args:
        origin: (2,) ray origin in the world frame.
        directions: (B, 2) unit vectors.
        max_range: rays longer than this report ``max_range``.
        segments: (N, 4) walls ``x0, y0, x1, y1``.
        circles: (K, 3) landmarks ``x, y, r``.

    Returns:
        ranges (B,), the index of the wall hit (-1 if none) and the index of the circle hit
        (-1 if none). At most one of the two indices is >= 0 per beam.
    """
    seg, cir = _as_shapes(segments, circles)
    o = (float(origin[0]), float(origin[1]))
    walls, circ = _near_shapes(o, float(max_range), seg, cir)
    dirs = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).T)
    return _cast(o, dirs, float(max_range), _Candidates(seg, cir, walls, circ))


def beam_directions(theta: float, angles: FloatArray) -> FloatArray:
    """Unit vectors (B, 2) of beams at robot-frame ``angles`` for a robot heading ``theta``."""
    a = theta + angles
    return np.column_stack([np.cos(a), np.sin(a)])


def _distinct_rows(rows: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """``np.unique(rows, axis=0, return_inverse=True)`` reversed (inverse, distinct rows),
    on bit-packed rows (``np.unique`` on boolean rows is slow)."""
    n = rows.shape[0]
    packed = np.packbits(rows, axis=1)
    words = np.zeros((n, -(-packed.shape[1] // 8) * 8), dtype=np.uint8)
    words[:, : packed.shape[1]] = packed
    words = words.view(np.uint64)
    order = np.lexsort(words.T[::-1])
    ordered = words[order]
    first = np.ones(n, dtype=bool)
    first[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    set_of_row = np.empty(n, dtype=np.intp)
    set_of_row[order] = np.cumsum(first) - 1
    return set_of_row, rows[order[first]]


#: Largest cell-by-shape membership table (entries) a :class:`LidarScene` builds; bigger
#: maps get coarser cells.
_MAX_MEMBERSHIP = 1 << 25


class LidarScene:
    """A static map's walls and circles, bucketed for fast scans from anywhere in it.

    The bounding box of the shapes is cut into square cells of ``cell`` metres (coarser if
    the map is huge); each cell keeps the walls within ``max_range`` and the circles whose
    surface is within ``max_range`` of some point of the cell (tested from the cell centre
    with half the cell diagonal of margin). Cells with the same shapes share one
    :class:`_Candidates`, built the first time a scan needs it. A scan from outside the box
    tests every shape.

    A candidate set is a superset of the exact per-position culling of :func:`raycast`, and
    a shape that is culled there cannot be hit within ``max_range``, so both give the same
    scans.
    """

    def __init__(
        self,
        segments: FloatArray,
        circles: FloatArray,
        max_range: float,
        cell: float = 0.1,
    ) -> None:
        if not (np.isfinite(cell) and cell > 0):
            raise ValueError(f"LidarScene cell must be > 0 m, got {cell!r}")
        seg, cir = _as_shapes(segments, circles)
        self.segments, self.circles = seg, cir
        self.max_range = float(max_range)
        self.all_shapes = _Candidates(
            seg, cir, np.arange(len(seg), dtype=np.int64), np.arange(len(cir), dtype=np.int64)
        )
        xs = np.concatenate([seg[:, 0], seg[:, 2], cir[:, 0] - cir[:, 2], cir[:, 0] + cir[:, 2]])
        ys = np.concatenate([seg[:, 1], seg[:, 3], cir[:, 1] - cir[:, 2], cir[:, 1] + cir[:, 2]])
        self._x0 = float(xs.min()) if xs.size else 0.0
        self._y0 = float(ys.min()) if ys.size else 0.0
        width = float(xs.max()) - self._x0 if xs.size else 0.0
        height = float(ys.max()) - self._y0 if ys.size else 0.0
        n_shapes = len(seg) + len(cir)
        while True:
            self._nx = max(1, math.ceil(width / cell)) if n_shapes else 0
            self._ny = max(1, math.ceil(height / cell)) if n_shapes else 0
            if self._nx * self._ny * n_shapes <= _MAX_MEMBERSHIP:
                break
            cell *= 2.0
        self.cell = float(cell)
        # cell -> set index (a list: cheaper to index than an array), set -> member shapes
        self._set_of_cell: list[int] = []
        self._members = np.zeros((0, n_shapes), dtype=bool)
        if n_shapes:
            set_of_cell, self._members = self._bucket()
            self._set_of_cell = set_of_cell.tolist()
        self._sets: list[_Candidates | None] = [None] * len(self._members)

    def _bucket(self) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
        """The set index of every cell and the member shapes (walls, then circles) of every
        distinct set."""
        nx, ny, g = self._nx, self._ny, self.cell
        n_walls = len(self.segments)
        reach = self.max_range + 0.5 * math.sqrt(2.0) * g + 1e-9
        cx = self._x0 + (np.arange(nx) + 0.5) * g
        cy = self._y0 + (np.arange(ny) + 0.5) * g
        member = np.zeros((ny, nx, n_walls + len(self.circles)), dtype=bool)

        def window(lo: float, hi: float, origin: float, n: int) -> slice:
            return slice(max(0, int((lo - origin) / g) - 1), min(n, int((hi - origin) / g) + 2))

        for i, (x0, y0, x1, y1) in enumerate(self.segments.tolist()):
            sx = window(min(x0, x1) - reach, max(x0, x1) + reach, self._x0, nx)
            sy = window(min(y0, y1) - reach, max(y0, y1) + reach, self._y0, ny)
            gx, gy = np.meshgrid(cx[sx], cy[sy])
            ex, ey = x1 - x0, y1 - y0
            len2 = ex * ex + ey * ey
            t = ((gx - x0) * ex + (gy - y0) * ey) / len2 if len2 > 0 else np.zeros_like(gx)
            t = np.minimum(np.maximum(t, 0.0), 1.0)
            member[sy, sx, i] = np.hypot(gx - (x0 + t * ex), gy - (y0 + t * ey)) <= reach
        for i, (x, y, r) in enumerate(self.circles.tolist()):
            sx = window(x - reach - r, x + reach + r, self._x0, nx)
            sy = window(y - reach - r, y + reach + r, self._y0, ny)
            gx, gy = np.meshgrid(cx[sx], cy[sy])
            member[sy, sx, n_walls + i] = np.hypot(gx - x, gy - y) <= reach + r
        return _distinct_rows(member.reshape(nx * ny, -1))

    def candidates(self, x: float, y: float) -> _Candidates:
        """The shapes a scan from (x, y) has to test."""
        ix = math.floor((x - self._x0) / self.cell)
        iy = math.floor((y - self._y0) / self.cell)
        if not (0 <= ix < self._nx and 0 <= iy < self._ny):
            return self.all_shapes
        k = self._set_of_cell[iy * self._nx + ix]
        cand = self._sets[k]
        if cand is None:
            ids = np.flatnonzero(self._members[k])
            n_walls = len(self.segments)
            walls, circles = ids[ids < n_walls], ids[ids >= n_walls] - n_walls
            cand = self._sets[k] = _Candidates(self.segments, self.circles, walls, circles)
        return cand


class Lidar:
    """A 2-D LRF that scans a static world of segments and circles."""

    def __init__(self, params: LidarParams | None = None) -> None:
        self.params = params or LidarParams()
        self.angles = self.params.angles
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)
        self._cos_sin = np.stack([self._cos, self._sin])
        self._max_range = float(self.params.max_range)
        self._noise_std = math.sqrt(self.params.range_noise_var)

    def scene(self, segments: FloatArray, circles: FloatArray) -> LidarScene:
        """Bucket a static map for :meth:`scan_scene` (build it once per map)."""
        return LidarScene(segments, circles, self._max_range)

    def _directions(self, theta: float) -> FloatArray:
        """Beam unit vectors (2, B), rows dx, dy, for a robot heading ``theta``."""
        c, s = math.cos(theta), math.sin(theta)
        # (c cos - s sin, s cos + c sin), evaluated term by term like the formula
        return np.einsum("ik,kj->ij", np.array(((c, -s), (s, c))), self._cos_sin)

    def scan(
        self,
        pose: FloatArray,
        segments: FloatArray,
        circles: FloatArray,
        rng: np.random.Generator | None = None,
    ) -> tuple[FloatArray, IntArray, IntArray]:
        """Ranges (B,), wall ids and landmark ids seen from ``pose`` (x, y, theta).

        Range noise (if ``range_noise_var`` > 0) is drawn from ``rng``, on hits only.
        """
        self._check_rng(rng)
        seg, cir = _as_shapes(segments, circles)
        o = (float(pose[0]), float(pose[1]))
        walls, circ = _near_shapes(o, self._max_range, seg, cir)
        cand = _Candidates(seg, cir, walls, circ)
        return self._scan(o, float(pose[2]), cand, rng)

    def scan_scene(
        self,
        pose: FloatArray,
        scene: LidarScene,
        rng: np.random.Generator | None = None,
    ) -> tuple[FloatArray, IntArray, IntArray]:
        """:meth:`scan` of a prebuilt :class:`LidarScene` (the same scan, faster)."""
        self._check_rng(rng)
        x, y = float(pose[0]), float(pose[1])
        return self._scan((x, y), float(pose[2]), scene.candidates(x, y), rng)

    def _check_rng(self, rng: np.random.Generator | None) -> None:
        if rng is None and self._noise_std > 0:
            raise ValueError("a noisy lidar (range_noise_var > 0) needs an rng")

    def _scan(
        self,
        origin: tuple[float, float],
        theta: float,
        cand: _Candidates,
        rng: np.random.Generator | None,
    ) -> tuple[FloatArray, IntArray, IntArray]:
        mr = self._max_range
        ranges, wall_id, lm_id = _cast(origin, self._directions(theta), mr, cand)
        if self._noise_std > 0:
            hit = ranges < mr
            noisy = rng.standard_normal(ranges.shape[0])
            noisy *= self._noise_std
            noisy += ranges
            np.maximum(noisy, 0.0, out=noisy)
            np.minimum(noisy, mr, out=noisy)
            np.copyto(ranges, noisy, where=hit)
        return ranges, wall_id, lm_id
