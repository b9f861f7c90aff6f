"""A spatial index of landmark slots, so the gated filters touch only nearby landmarks.

CESLAM and ACSLAM evaluate only landmarks whose predicted measurement lies inside the LRF's
range and field of view. Checking that for every landmark of every particle would cost
O(M K) per step; instead :class:`SlotGrid` keeps, for each square cell of the world, the
set of landmark *slots* that some particle's copy of that landmark has occupied. A query
for the cells covering the robot's sensor footprint returns a small candidate set, a
SUPERSET of the slots that can be in range for any particle; the exact gate is then applied
to the candidates only. The per-step cost therefore depends on the landmark density near
the robot, not on the size of the map.

The superset property holds because (i) a slot is registered in the cell of every position
written for it (new landmarks and EKF updates that cross a cell boundary), (ii) resampling
only copies positions that already exist, and (iii) entries are never removed. Stale
entries only cost a few extra candidates.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .steps import FloatArray, IntArray


class SlotGrid:
    """Cell -> set of landmark slots, with cell size ``cell`` (m)."""

    def __init__(self, cell: float) -> None:
        if not (math.isfinite(cell) and cell > 0.0):
            raise ValueError(f"cell must be finite and > 0, got {cell!r}")
        self.cell = float(cell)
        self._cells: dict[tuple[int, int], set[int]] = {}

    def __len__(self) -> int:
        return len(self._cells)

    def cell_of(self, positions: FloatArray) -> NDArray[np.int64]:
        """Integer cell coordinates (..., 2) of world positions (..., 2)."""
        return np.floor(np.asarray(positions) / self.cell).astype(np.int64)

    def register(self, slots: IntArray, positions: FloatArray) -> None:
        """Record that each slot has a copy at the matching position (N,) / (N, 2)."""
        slots = np.asarray(slots, dtype=np.int64).ravel()
        if slots.size == 0:
            return
        keys = self.cell_of(np.asarray(positions).reshape(-1, 2))
        pairs = set(zip(keys[:, 0].tolist(), keys[:, 1].tolist(), slots.tolist(), strict=True))
        cells = self._cells
        for i, j, slot in pairs:
            bucket = cells.get((i, j))
            if bucket is None:
                cells[(i, j)] = {slot}
            else:
                bucket.add(slot)

    def register_moved(self, slots: IntArray, old: FloatArray, new: FloatArray) -> None:
        """Register the slots whose position moved into another cell (EKF updates)."""
        old_cells = self.cell_of(old)
        new_cells = self.cell_of(new)
        moved = np.any(old_cells != new_cells, axis=-1)
        if moved.any():
            self.register(np.asarray(slots)[moved], np.asarray(new)[moved])

    def query(self, lo: FloatArray, hi: FloatArray) -> IntArray:
        """Sorted unique slots registered in the cells overlapping the box [lo, hi]."""
        (i0, j0), (i1, j1) = self.cell_of(lo).tolist(), self.cell_of(hi).tolist()
        cells = self._cells
        found: set[int] = set()
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                bucket = cells.get((i, j))
                if bucket:
                    found.update(bucket)
        out = np.fromiter(found, dtype=np.int64, count=len(found))
        out.sort()
        return out


def sector_bounds(
    poses: FloatArray, radius: float, half_fov: float
) -> tuple[FloatArray, FloatArray]:
    """Axis-aligned box (lo, hi) containing the sensor sectors of all poses (M, 3).

    Each sector is the disc sector of ``radius`` spanning ``heading +- half_fov``. The
    particles' headings lie within ``spread`` of the first one, so every sector lies in the
    sector of half-angle ``half_fov + spread`` around that heading, placed anywhere in the
    box of the particles' positions. That sector's box is spanned by its apex, its two edge
    points and the axis-extreme points (0, 90, 180, 270 degrees) inside its arc.
    """
    x, y, th = poses[:, 0], poses[:, 1], poses[:, 2]
    th0 = float(th[0])
    rel = th - th0
    spread = float(np.abs(np.arctan2(np.sin(rel), np.cos(rel))).max())
    half = min(half_fov + spread, math.pi)
    angles = [th0 - half, th0 + half]
    for axis in (0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi):
        if abs(math.remainder(axis - th0, 2.0 * math.pi)) <= half:
            angles.append(axis)
    px = [0.0] + [radius * math.cos(a) for a in angles]
    py = [0.0] + [radius * math.sin(a) for a in angles]
    lo = np.array([float(x.min()) + min(px), float(y.min()) + min(py)])
    hi = np.array([float(x.max()) + max(px), float(y.max()) + max(py)])
    return lo, hi
