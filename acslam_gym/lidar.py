"""The simulated laser range finder: ray casting against segments and circles.

The paper's LRF covers 180 degrees (0..180 deg of the scan, -90..+90 deg around the
heading) with 1.10 m range (110 px at 1 px = 1 cm, see docs/paper-reading.md#units-and-scale):
that is the default.

A scan is one compiled kernel (:func:`cast_rays`): a loop over the beams, and for each beam a
loop over the walls and circles near the robot, with the ray-segment and ray-circle
intersections written out as in pymunk's queries. :class:`LidarScene` buckets a static map's
shapes on a grid once, so a scan only tests the shapes that can be within range of the
robot's grid cell. :mod:`acslam_gym.sensor_reference` holds the same cast in plain numpy (the
tests' oracle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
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


@njit(cache=True, error_model="numpy")
def cast_rays(
    ox: float,
    oy: float,
    c: float,
    s: float,
    cos_b: FloatArray,
    sin_b: FloatArray,
    max_range: float,
    segments: FloatArray,
    wall_ids: IntArray,
    circles: FloatArray,
    circle_ids: IntArray,
    ranges: FloatArray,
    wall_hit: IntArray,
    circle_hit: IntArray,
) -> None:
    """Cast beam ``j`` from ``o = (ox, oy)`` along ``d = (c cos_j - s sin_j, s cos_j + c sin_j)``
    (the robot-frame direction ``(cos_j, sin_j)`` turned by the heading whose cosine and sine
    are ``c``, ``s``) against the walls ``segments[wall_ids]`` and circles
    ``circles[circle_ids]``; writes ``ranges``, ``wall_hit`` and ``circle_hit`` (map index of
    the shape hit, -1 if none) of every beam.

    Wall ``a + u e`` (``0 <= u <= 1``, ``e = b - a``): ``o + t d = a + u e`` gives, with the
    cross products ``q x e`` and ``q x d`` of ``q = a - o`` over ``d x e``,
    ``t = (q x e) / (d x e)`` and ``u = (q x d) / (d x e)``. Circle (centre ``m``, radius
    ``R``): with ``f = o - m``, ``b = f . d`` and ``k = |f|^2 - R^2`` the first crossing is
    ``t = -b - sqrt(b^2 - k)``; an origin inside the circle (``k <= 0``) hits at ``t = 0``.
    The nearest ``t >= 0`` wins (walls before circles on a tie); one farther than
    ``max_range`` is no hit.
    """
    for j in range(cos_b.shape[0]):
        dx = c * cos_b[j] - s * sin_b[j]
        dy = s * cos_b[j] + c * sin_b[j]
        best = math.inf
        best_wall = -1
        best_circle = -1
        for w in wall_ids:
            x0, y0, x1, y1 = segments[w, 0], segments[w, 1], segments[w, 2], segments[w, 3]
            ex, ey = x1 - x0, y1 - y0
            inv = 1.0 / (ey * dx - ex * dy)  # 1 / (d x e), +-inf for a parallel beam
            qy, qx = oy - y0, x0 - ox  # -q_y and q_x (the signs of the cross products)
            u = (qy * dx + qx * dy) * inv
            t = (qy * ex + qx * ey) * inv
            if not (u - 1.0) * u > 0.0 and t >= 0.0 and t < best:  # 0 <= u <= 1, ahead
                best, best_wall = t, w
        for k in circle_ids:
            fx, fy = ox - circles[k, 0], oy - circles[k, 1]
            kk = fx * fx + fy * fy - circles[k, 2] ** 2
            b = fx * dx + fy * dy
            disc = b * b - kk
            if kk <= 0.0:
                t = 0.0
            elif disc >= 0.0:
                t = -(b + math.sqrt(disc))
            else:
                continue
            if t >= 0.0 and t < best:
                best, best_wall, best_circle = t, -1, k
        if best > max_range:
            ranges[j] = max_range
            wall_hit[j] = -1
            circle_hit[j] = -1
        else:
            ranges[j] = best
            wall_hit[j] = best_wall
            circle_hit[j] = best_circle


@njit(cache=True)
def add_range_noise(ranges: FloatArray, draws: FloatArray, std: float, max_range: float) -> None:
    """Gaussian range noise on the hits: ``r + std z``, clipped to ``[0, max_range]``
    (``draws`` are the standard normal draws ``z``, one per beam)."""
    for j in range(ranges.shape[0]):
        if ranges[j] < max_range:
            ranges[j] = min(max(draws[j] * std + ranges[j], 0.0), max_range)


def _as_shapes(segments: FloatArray, circles: FloatArray) -> tuple[FloatArray, FloatArray]:
    seg = np.ascontiguousarray(np.asarray(segments, dtype=np.float64).reshape(-1, 4))
    cir = np.ascontiguousarray(np.asarray(circles, dtype=np.float64).reshape(-1, 3))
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
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    b = d.shape[0]
    ranges = np.empty(b)
    wall_hit = np.empty(b, dtype=np.int64)
    circle_hit = np.empty(b, dtype=np.int64)
    cast_rays(o[0], o[1], 1.0, 0.0, np.ascontiguousarray(d[:, 0]), np.ascontiguousarray(d[:, 1]),
              float(max_range), seg, walls, cir, circ, ranges, wall_hit, circle_hit)
    return ranges, wall_hit, circle_hit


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
    with half the cell diagonal of margin). Cells with the same shapes share one pair of
    index arrays (walls, circles). A scan from outside the box tests every shape.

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
        self.all_shapes = (np.arange(len(seg), dtype=np.int64), np.arange(len(cir), dtype=np.int64))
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
        n_walls = len(seg)
        self._sets: list[tuple[IntArray, IntArray]] = []
        for member in self._members:
            ids = np.flatnonzero(member)
            self._sets.append((ids[ids < n_walls], ids[ids >= n_walls] - n_walls))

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

    def candidates(self, x: float, y: float) -> tuple[IntArray, IntArray]:
        """The walls and circles (index arrays) a scan from (x, y) has to test."""
        ix = math.floor((x - self._x0) / self.cell)
        iy = math.floor((y - self._y0) / self.cell)
        if not (0 <= ix < self._nx and 0 <= iy < self._ny):
            return self.all_shapes
        return self._sets[self._set_of_cell[iy * self._nx + ix]]


class Lidar:
    """A 2-D LRF that scans a static world of segments and circles.

    A scan returns fresh arrays; :meth:`scan_scene_into` fills the caller's (the world's
    per-step buffers).
    """

    def __init__(self, params: LidarParams | None = None) -> None:
        self.params = params or LidarParams()
        self.angles = self.params.angles
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)
        self._max_range = float(self.params.max_range)
        self._noise_std = math.sqrt(self.params.range_noise_var)

    def scene(self, segments: FloatArray, circles: FloatArray) -> LidarScene:
        """Bucket a static map for :meth:`scan_scene` (build it once per map)."""
        return LidarScene(segments, circles, self._max_range)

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
        out = self._buffers()
        self._scan(o, float(pose[2]), seg, walls, cir, circ, rng, out)
        return out

    def scan_scene(
        self,
        pose: FloatArray,
        scene: LidarScene,
        rng: np.random.Generator | None = None,
    ) -> tuple[FloatArray, IntArray, IntArray]:
        """:meth:`scan` of a prebuilt :class:`LidarScene` (the same scan, faster)."""
        out = self._buffers()
        self.scan_scene_into(pose, scene, rng, out)
        return out

    def scan_scene_into(
        self,
        pose: FloatArray | tuple[float, float, float],
        scene: LidarScene,
        rng: np.random.Generator | None,
        out: tuple[FloatArray, IntArray, IntArray],
    ) -> None:
        """:meth:`scan_scene` into ``out = (ranges, wall ids, landmark ids)``, each (B,)."""
        self._check_rng(rng)
        x, y = float(pose[0]), float(pose[1])
        walls, circ = scene.candidates(x, y)
        self._scan((x, y), float(pose[2]), scene.segments, walls, scene.circles, circ, rng, out)

    def _buffers(self) -> tuple[FloatArray, IntArray, IntArray]:
        b = self._cos.shape[0]
        return np.empty(b), np.empty(b, dtype=np.int64), np.empty(b, dtype=np.int64)

    def _check_rng(self, rng: np.random.Generator | None) -> None:
        if rng is None and self._noise_std > 0:
            raise ValueError("a noisy lidar (range_noise_var > 0) needs an rng")

    def _scan(
        self,
        origin: tuple[float, float],
        theta: float,
        segments: FloatArray,
        walls: IntArray,
        circles: FloatArray,
        circ: IntArray,
        rng: np.random.Generator | None,
        out: tuple[FloatArray, IntArray, IntArray],
    ) -> None:
        mr = self._max_range
        ranges, wall_hit, circle_hit = out
        cast_rays(origin[0], origin[1], math.cos(theta), math.sin(theta), self._cos, self._sin,
                  mr, segments, walls, circles, circ, ranges, wall_hit, circle_hit)
        if self._noise_std > 0:
            add_range_noise(ranges, rng.standard_normal(ranges.shape[0]), self._noise_std, mr)
