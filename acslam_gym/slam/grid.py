"""A spatial index of landmark slots, so the gated filters touch only nearby landmarks.

CESLAM and ACSLAM evaluate only landmarks whose predicted measurement lies inside the LRF's
range and field of view. Testing that gate on every landmark of every particle would cost
O(M K) per step; instead :class:`SlotGrid` keeps, for each square cell of the world, the
landmark *slots* that some particle's copy of that landmark has occupied. A query for the
cells covering the sensor footprint of all particles returns a small candidate set, a
SUPERSET of the slots that can be in range for any particle; the exact gate is then tested
on the candidates only. The per-step cost therefore follows the landmark density near the
robot, not the size of the map.

The superset property holds because (i) a slot is registered in the cell of every position
written for it (new landmarks and EKF updates that cross a cell boundary), (ii) resampling
only copies positions that already exist, and (iii) entries are never removed. Stale entries
only cost a few extra candidates.

The index lives in plain arrays that the step kernels of :mod:`.kernels` read and extend in
place: a cell table (open addressing: cell key -> first entry) and linked entry arrays
(slot, next entry).
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from .types import FloatArray, IntArray


class SlotGrid:
    """Cell -> landmark slots, with cell size ``cell`` (m)."""

    def __init__(self, cell: float, capacity: int = 256) -> None:
        if not (math.isfinite(cell) and cell > 0.0):
            raise ValueError(f"cell must be finite and > 0, got {cell!r}")
        self.cell = float(cell)
        self.head = kernels.new_grid()
        self.entry_slot = np.zeros(max(int(capacity), 1), dtype=np.int64)
        self.entry_next = np.zeros(max(int(capacity), 1), dtype=np.int64)
        #: [entries, occupied cells]
        self.n_entries = np.zeros(2, dtype=np.int64)
        #: bumped whenever an array is reallocated (so holders of the arrays refresh them)
        self.layout = 0

    def __len__(self) -> int:
        """Number of occupied cells."""
        return int(self.n_entries[1])

    def reserve(self, extra: int) -> None:
        """Room for ``extra`` more entries and cells (the kernels never reallocate; the cell
        table is kept at most half full)."""
        cells = int(self.n_entries[1]) + int(extra)
        if 2 * cells > self.head.shape[0]:
            size = self.head.shape[0]
            while 2 * cells > size:
                size *= 2
            table = kernels.new_grid(size)
            kernels.grid_rehash(self.head, table)
            self.head = table
            self.layout += 1
        need = int(self.n_entries[0]) + int(extra)
        if need > self.entry_slot.shape[0]:
            size = max(2 * self.entry_slot.shape[0], need)
            for name in ("entry_slot", "entry_next"):
                old = getattr(self, name)
                new = np.zeros(size, dtype=np.int64)
                new[: old.shape[0]] = old
                setattr(self, name, new)
            self.layout += 1

    def register(self, slots: IntArray, positions: FloatArray) -> None:
        """Record that each slot has a copy at the matching position (N,) / (N, 2)."""
        slots = np.asarray(slots, dtype=np.int64).ravel()
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        self.reserve(slots.size)
        for s, (x, y) in zip(slots.tolist(), pos.tolist(), strict=True):
            kernels.grid_add(self.head, self.entry_slot, self.entry_next, self.n_entries, s,
                             x, y, self.cell)

    def query(self, lo: FloatArray, hi: FloatArray, n_slots: int | None = None) -> IntArray:
        """Sorted distinct slots registered in the cells overlapping the box [lo, hi]."""
        limit = int(self.entry_slot[: int(self.n_entries[0])].max(initial=-1)) + 1
        return kernels.grid_query(self.head, self.entry_slot, self.entry_next, self.cell,
                                  float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]),
                                  limit if n_slots is None else int(n_slots))


def sector_bounds(
    poses: FloatArray, radius: float, half_fov: float
) -> tuple[FloatArray, FloatArray]:
    """Axis-aligned box (lo, hi) containing the sensor sectors of all poses (M, 3)
    (:func:`.kernels.sector_box`)."""
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    x0, y0, x1, y1 = kernels.sector_box(poses, poses.shape[0], float(radius), float(half_fov))
    return np.array([x0, y0]), np.array([x1, y1])
