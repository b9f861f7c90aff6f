"""Plain numpy versions of the sensor step's kernels, written for reading (the tests' oracle).

* :func:`cast_reference`: the ray cast of :func:`acslam_gym.lidar.cast_rays`, every beam
  against every shape at once (no culling);
* :func:`extract_reference`: the landmark extraction of
  :func:`acslam_gym.landmarks.find_landmarks`, cluster by cluster;
* :func:`coverage_reference`: the cells a scan covers in
  :func:`acslam_gym.coverage.mark_seen`, tested for every cell of the grid (no window).

Same formulas as the kernels; sums may be taken in another order, so results agree to
rounding (the tests say how closely).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .landmarks import DEGENERATE, ExtractorParams

FloatArray = NDArray[np.float64]


def cast_reference(
    origin: FloatArray,
    directions: FloatArray,
    max_range: float,
    segments: FloatArray,
    circles: FloatArray,
) -> tuple[FloatArray, NDArray[np.int64], NDArray[np.int64]]:
    """Ranges (B,), wall and circle index hit by rays from ``origin`` along ``directions``
    (B, 2) against walls ``segments`` (N, 4) and circles (K, 3); -1 for no hit.

    Wall ``a + u e``: ``t = (q x e) / (d x e)``, ``u = (q x d) / (d x e)``, ``q = a - o``, a hit
    needs ``0 <= u <= 1`` and ``t >= 0``. Circle: ``t = -b - sqrt(b^2 - k)`` with
    ``f = o - m``, ``b = f . d``, ``k = |f|^2 - R^2`` (``t = 0`` from inside).
    """
    ox, oy = float(origin[0]), float(origin[1])
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    dx, dy = d[:, 0][None, :], d[:, 1][None, :]
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    cir = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        x0, y0 = seg[:, 0:1], seg[:, 1:2]
        ex, ey = seg[:, 2:3] - x0, seg[:, 3:4] - y0
        inv = 1.0 / (ey * dx - ex * dy)  # 1 / (d x e)
        qy, qx = oy - y0, x0 - ox
        u = (qy * dx + qx * dy) * inv
        t_wall = (qy * ex + qx * ey) * inv
        t_wall = np.where(~((u - 1.0) * u > 0.0) & (t_wall >= 0.0), t_wall, np.inf)
        fx, fy = ox - cir[:, 0:1], oy - cir[:, 1:2]
        k = fx * fx + fy * fy - cir[:, 2:3] ** 2
        b = fx * dx + fy * dy
        disc = b * b - k
        t_circle = np.where(disc >= 0.0, -(b + np.sqrt(np.maximum(disc, 0.0))), np.inf)
        t_circle = np.where(k <= 0.0, 0.0, t_circle)
        t_circle = np.where(t_circle >= 0.0, t_circle, np.inf)
    t = np.concatenate([t_wall, t_circle])  # (N + K, B): walls first, as in the kernel
    n_beams = d.shape[0]
    if t.shape[0] == 0:
        none = np.full(n_beams, -1, dtype=np.int64)
        return np.full(n_beams, float(max_range)), none, none.copy()
    j = np.argmin(t, axis=0)
    best = t[j, np.arange(n_beams)]
    hit = best <= max_range
    ranges = np.where(hit, best, float(max_range))
    n_walls = seg.shape[0]
    wall = np.where(hit & (j < n_walls), j, -1).astype(np.int64)
    circle = np.where(hit & (j >= n_walls), j - n_walls, -1).astype(np.int64)
    return ranges, wall, circle


def extract_reference(
    ranges: FloatArray,
    angles: FloatArray,
    max_range: float,
    params: ExtractorParams | None = None,
) -> list[tuple[float, float, float, int, int]]:
    """The landmarks of one scan as (range, bearing, radius, first beam, last beam) rows."""
    p = params or ExtractorParams()
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    valid = (r > 0.0) & (r < max_range - p.max_range_margin)
    # clusters: runs of valid beams without a jump between neighbours
    clusters: list[tuple[int, int]] = []
    start = None
    for i in range(len(r)):
        if not valid[i]:
            start = None
            continue
        joined = (start is not None and
                  abs(r[i] - r[i - 1]) <= min(r[i], r[i - 1]) * p.jump_rel + p.jump)
        if not joined:
            start = i
        if i == len(r) - 1 or not valid[i + 1] or not (
            abs(r[i + 1] - r[i]) <= min(r[i + 1], r[i]) * p.jump_rel + p.jump
        ):
            clusters.append((start, i))
    max_fit_radius = p.radius_bounds[1] if p.radius is None else p.radius
    found = []
    for s, e in clusters:
        if s > 0 and valid[s - 1] and r[s - 1] < r[s]:
            continue  # a nearer surface continues on the left
        if e < len(r) - 1 and valid[e + 1] and r[e + 1] < r[e]:
            continue  # ... or on the right
        n = e - s + 1
        if n < p.min_points:
            continue
        x, y = r[s : e + 1] * np.cos(a[s : e + 1]), r[s : e + 1] * np.sin(a[s : e + 1])
        chord = np.hypot(x[0] - x[-1], y[0] - y[-1])
        if chord > 2.0 * (max_fit_radius + np.sqrt(n) * p.max_residual) + 1e-6:
            continue
        # Kasa fit in centred coordinates
        u, v = x - x.mean(), y - y.mean()
        z = u * u + v * v
        m = np.array([[np.sum(u * u), np.sum(u * v)], [np.sum(u * v), np.sum(v * v)]])
        if not np.linalg.det(m) > DEGENERATE * m[0, 0] * m[1, 1]:
            continue  # collinear points
        cu, cv = np.linalg.solve(m, 0.5 * np.array([np.sum(u * z), np.sum(v * z)]))
        rad = np.sqrt(max(cu * cu + cv * cv + z.mean(), 0.0))
        if not (p.radius_bounds[0] <= rad <= p.radius_bounds[1]):
            continue
        cx, cy = x.mean() + cu, y.mean() + cv
        if np.hypot(cx, cy) <= r[s : e + 1].min():
            continue  # concave: a corner or a wall
        if p.radius is not None:
            if not (0.5 * p.radius <= rad <= 2.0 * p.radius):
                continue
            ux, uy = np.array([cx, cy]) / max(np.hypot(cx, cy), 1e-12)
            proj = x * ux + y * uy
            rho = proj + np.sqrt(np.maximum(p.radius**2 - (x * x + y * y - proj * proj), 0.0))
            cx, cy, rad = rho.mean() * ux, rho.mean() * uy, p.radius
        rms = np.sqrt(np.mean((np.hypot(x - cx, y - cy) - rad) ** 2))
        if not rms <= p.max_residual:
            continue
        found.append((float(np.hypot(cx, cy)), float(np.arctan2(cy, cx)), float(rad), s, e))
    return found


def coverage_reference(
    centres_x: FloatArray,
    centres_y: FloatArray,
    pose: FloatArray,
    ranges: FloatArray,
    angles: FloatArray,
    max_range: float,
    resolution: float,
) -> NDArray[np.bool_]:
    """Which cells (centres ``centres_x``, ``centres_y``, any shape) a scan from ``pose``
    covers: within the field of view, and no farther than the beam nearest the cell's
    bearing sees (its range plus half a cell, ``max_range`` for no hit)."""
    x, y, th = (float(v) for v in pose)
    a0, da = float(angles[0]), float(angles[1] - angles[0])
    half_fov = 0.5 * float(angles[-1] - angles[0]) + 0.5 * abs(da)
    dx, dy = centres_x - x, centres_y - y
    bearing = np.mod(np.arctan2(dy, dx) - th + np.pi, 2.0 * np.pi) - np.pi
    beam = np.rint((bearing - a0) / da)
    inside = (beam >= 0) & (beam < len(ranges)) & (np.abs(bearing) <= half_fov)
    j = np.where(inside, beam, 0).astype(np.intp)
    r = np.asarray(ranges, dtype=np.float64)[j]
    reach = np.where(r >= max_range, max_range, r + 0.5 * resolution)
    return inside & (np.hypot(dx, dy) <= reach)
