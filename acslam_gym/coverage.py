"""Ground-truth coverage: the share of the reachable free space that the LRF has seen.

This is the standard exploration metric (and the env's reward). The free space is
rasterised at ``resolution``; cells inside landmarks or crossed by walls are blocked, and
only the free cells connected to the start are counted ("reachable free space").
A free cell is seen once its centre lies inside a scan: within the field of view, and no
farther than the beam that points at it (plus half a cell for beams that hit something).
"""

from __future__ import annotations

import numpy as np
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


class CoverageGrid:
    """Seen / reachable cells of one map; ``update`` marks what a scan covers."""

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
        self.reachable = labels == lab
        self.n_reachable = int(self.reachable.sum())
        self.seen = np.zeros(self.shape, dtype=bool)
        self.n_seen = 0
        k = int(np.ceil(self.max_range / self.resolution)) + 1
        oy, ox = np.mgrid[-k : k + 1, -k : k + 1]
        self._off_x = ox.ravel()
        self._off_y = oy.ravel()

    @property
    def fraction(self) -> float:
        """Seen share of the reachable free space, in [0, 1]."""
        return self.n_seen / self.n_reachable if self.n_reachable else 1.0

    @property
    def seen_area_m2(self) -> float:
        return self.n_seen * self.resolution**2

    def reset(self) -> None:
        self.seen[:] = False
        self.n_seen = 0

    def update(self, pose: NDArray[np.float64], ranges: NDArray[np.float64]) -> int:
        """Mark the cells a scan taken at ``pose`` covers; returns the newly seen cell count."""
        res = self.resolution
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        ix = self._off_x + int(x / res)
        iy = self._off_y + int(y / res)
        inside = (ix >= 0) & (iy >= 0) & (ix < self.shape[1]) & (iy < self.shape[0])
        ix, iy = ix[inside], iy[inside]
        cand = self.reachable[iy, ix] & ~self.seen[iy, ix]
        if not np.any(cand):
            return 0
        ix, iy = ix[cand], iy[cand]
        dx = (ix + 0.5) * res - x
        dy = (iy + 0.5) * res - y
        dist = np.hypot(dx, dy)
        rel = np.mod(np.arctan2(dy, dx) - th + np.pi, 2 * np.pi) - np.pi
        beam = np.rint((rel - self._a0) / self._da).astype(np.int64)
        in_fov = (np.abs(rel) <= self._half_fov) & (beam >= 0) & (beam < len(ranges))
        beam = np.clip(beam, 0, len(ranges) - 1)
        r = ranges[beam]
        reach = np.where(r >= self.max_range, self.max_range, r + 0.5 * res)
        hit = in_fov & (dist <= reach)
        new = int(hit.sum())
        if new:
            self.seen[iy[hit], ix[hit]] = True
            self.n_seen += new
        return new
