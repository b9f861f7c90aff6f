"""The one particle-set representation shared by the four filters (Eq. 2).

A :class:`ParticleSet` of M particles stores, in plain arrays,

* ``poses`` (M, 3) float64: each particle's (x, y, theta),
* landmark means (M, K, 2) and covariances (M, K, 2, 2): landmark *slot* k of particle m,
* ``counts`` (M,): how many slots particle m uses (slots ``0 .. counts[m]-1`` are valid),
* observation counters (M, K): how often each landmark was observed,
* ``log_weights`` (M,).

K is a capacity that grows by amortised doubling when a particle needs another slot. Rows
beyond M (``row_capacity``) let ACSLAM change its population without reallocating.

**Correspondence.** With unknown correspondence each particle numbers its own landmarks in
the order it created them. With known correspondence the slots are keyed by landmark id
through ONE id -> slot mapping shared by all particles (:attr:`slot_of_id`): every particle
creates a landmark the first time its id is seen, so the slot is the same in all particles.

**Resampling copies maps.** After :meth:`resample` every particle owns its own rows; no
array is shared between particles (the aliasing bug of PythonRobotics' FastSLAM, whose
resampled particles share one map, cannot happen). To keep the cost of that copy
proportional to the landmarks that actually differ, the set tracks *dirty* slots: a slot is
clean when all rows hold bit-identical values for it (true after landmarks have not been
touched for a while, because all particles then descend from one ancestor). Resampling
copies the dirty columns only; clean columns are already equal in every row, so copying
them would not change a single byte. Every few resamplings, dirty columns that have become
identical in every row are marked clean again. The result is exactly that of copying whole
maps, at a cost that depends on the recently touched landmarks, not on the map size.

The arrays are exposed read-only; write through the methods, which keep the dirty set
(and the optional :class:`~acslam_gym.slam.grid.SlotGrid`) up to date. The filters' step
kernels (:mod:`.kernels`) write the same arrays in place (:meth:`ParticleSet.state`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from . import kernels
from .grid import SlotGrid
from .types import FloatArray, IntArray


def _readonly(a: np.ndarray) -> np.ndarray:
    view = a.view()
    view.flags.writeable = False
    return view


class ParticleSet:
    """Particles with their own landmark maps; see the module docstring."""

    def __init__(
        self,
        n: int,
        initial_pose: ArrayLike = (0.0, 0.0, 0.0),
        *,
        capacity: int = 16,
        row_capacity: int | None = None,
        grid: SlotGrid | None = None,
    ) -> None:
        if n < 1:
            raise ValueError(f"a particle set needs n >= 1 particles, got {n}")
        rows = max(int(n), int(row_capacity or 0))
        cap = max(int(capacity), 1)
        pose = np.asarray(initial_pose, dtype=np.float64)
        if pose.shape != (3,):
            raise ValueError(f"initial_pose must have shape (3,), got shape {pose.shape}")
        self._n = int(n)
        self._poses = np.tile(pose, (rows, 1))
        self._log_w = np.full(rows, -math.log(n))
        self._count = np.zeros(rows, dtype=np.int64)
        self._mu = np.zeros((rows, cap, 2))
        self._sigma = np.tile(np.eye(2), (rows, cap, 1, 1))
        self._n_obs = np.zeros((rows, cap), dtype=np.int64)
        #: existence log odds of each landmark copy (kernels.existence_hit, existence_misses)
        self._exist = np.zeros((rows, cap))
        # dirty slots: a flag per slot, their list, and the slots written since the last
        # clean check (see kernels.resample_particles)
        self._dirty = np.zeros(cap, dtype=np.bool_)
        self._written = np.zeros(cap, dtype=np.bool_)
        self._dirty_list = np.zeros(cap, dtype=np.int64)
        self._n_dirty = np.zeros(1, dtype=np.int64)
        self._resamples = np.zeros(1, dtype=np.int64)
        self._grid = grid
        #: Known correspondence: landmark id -> slot, shared by all particles.
        self.slot_of_id: dict[int, int] = {}
        self._id_of_slot: list[int] = []
        #: the same mapping as a compiled table (:func:`.kernels.known_slots`)
        self.id_table = kernels.new_grid(16)
        #: bumped whenever an array is reallocated (so holders of the arrays refresh them)
        self.layout = 0
        self._refresh_views()

    def _refresh_views(self) -> None:
        """Forget the read-only views (after any reallocation or change of M); they are
        made again on first use."""
        self._views: dict[str, np.ndarray] = {}

    def _view(self, name: str) -> np.ndarray:
        view = self._views.get(name)
        if view is None:
            view = self._views[name] = _readonly(getattr(self, name)[: self._n])
        return view

    # -- sizes ------------------------------------------------------------------------------

    @property
    def n(self) -> int:
        """Number of (active) particles M."""
        return self._n

    @property
    def capacity(self) -> int:
        """Landmark slots allocated per particle (K)."""
        return self._mu.shape[1]

    @property
    def row_capacity(self) -> int:
        return self._poses.shape[0]

    @property
    def max_count(self) -> int:
        return kernels.largest_count(self._count, self._n)

    # -- read-only views ------------------------------------------------------------------

    @property
    def poses(self) -> FloatArray:
        return self._view("_poses")

    @property
    def log_weights(self) -> FloatArray:
        return self._view("_log_w")

    @property
    def counts(self) -> IntArray:
        return self._view("_count")

    @property
    def means(self) -> FloatArray:
        """Landmark means (M, K, 2); only slots below ``counts[m]`` are meaningful."""
        return self._view("_mu")

    @property
    def covariances(self) -> FloatArray:
        return self._view("_sigma")

    @property
    def observation_counts(self) -> IntArray:
        return self._view("_n_obs")

    @property
    def existence(self) -> FloatArray:
        """Existence log odds (M, K) of each landmark copy (+inf: a preloaded landmark)."""
        return self._view("_exist")

    @property
    def dirty_slots(self) -> frozenset[int]:
        """Slots whose values may differ between rows (see the module docstring)."""
        return frozenset(self._dirty_list[: int(self._n_dirty[0])].tolist())

    @property
    def id_of_slot(self) -> IntArray:
        """Known correspondence: the landmark id of each slot (empty otherwise)."""
        return np.asarray(self._id_of_slot, dtype=np.int64)

    @property
    def has_grid(self) -> bool:
        return self._grid is not None

    def grid_index(self) -> SlotGrid:
        """The spatial index of the landmark copies (a ValueError if the set has none)."""
        if self._grid is None:
            raise ValueError("this particle set was created without a grid")
        return self._grid

    def state(self) -> tuple:
        """The writable arrays the step kernels work on, in their argument order: poses,
        log weights, counts, means, covariances, observation counts, dirty flags, written
        flags, dirty list, number of dirty slots, existence log odds."""
        return (self._poses, self._log_w, self._count, self._mu, self._sigma, self._n_obs,
                self._dirty, self._written, self._dirty_list, self._n_dirty, self._exist)

    # -- writes ------------------------------------------------------------------------------

    def set_poses(self, poses: FloatArray) -> None:
        self._poses[: self._n] = poses

    def set_pose_rows(self, rows: IntArray, poses: FloatArray) -> None:
        self._poses[rows] = poses

    def set_log_weights(self, log_weights: FloatArray) -> None:
        self._log_w[: self._n] = log_weights

    def add_log_weights(self, increments: FloatArray) -> None:
        self._log_w[: self._n] += increments

    def ensure_capacity(self, k: int) -> None:
        """Make room for ``k`` slots per particle, doubling the capacity as needed."""
        cap = self.capacity
        if k <= cap:
            return
        new_cap = max(2 * cap, int(k))
        rows = self.row_capacity
        mu = np.zeros((rows, new_cap, 2))
        sigma = np.tile(np.eye(2), (rows, new_cap, 1, 1))
        n_obs = np.zeros((rows, new_cap), dtype=np.int64)
        exist = np.zeros((rows, new_cap))
        mu[:, :cap] = self._mu
        sigma[:, :cap] = self._sigma
        n_obs[:, :cap] = self._n_obs
        exist[:, :cap] = self._exist
        self._mu, self._sigma, self._n_obs, self._exist = mu, sigma, n_obs, exist
        for name, dtype in (("_dirty", np.bool_), ("_written", np.bool_),
                            ("_dirty_list", np.int64)):
            old = getattr(self, name)
            new = np.zeros(new_cap, dtype=dtype)
            new[:cap] = old
            setattr(self, name, new)
        self.layout += 1
        self._refresh_views()

    def _flat(self, rows: IntArray, slots: IntArray) -> IntArray:
        return rows * self.capacity + slots

    def gather(self, rows: IntArray, slots: IntArray) -> tuple[FloatArray, FloatArray]:
        """Copies of the (mean (N, 2), covariance (N, 2, 2)) of landmark pairs."""
        flat = self._flat(rows, slots)
        mu = self._mu.reshape(-1, 2).take(flat, axis=0)
        sigma = self._sigma.reshape(-1, 2, 2).take(flat, axis=0)
        return mu, sigma

    def gather_columns(self, slots: IntArray) -> tuple[FloatArray, FloatArray]:
        """Copies of the slots ``slots`` (C,) of every particle: (M, C, 2), (M, C, 2, 2)."""
        n = self._n
        return self._mu[:n].take(slots, axis=1), self._sigma[:n].take(slots, axis=1)

    def _touch(self, slots: IntArray) -> None:
        """Mark slots written: dirty, and not worth an equality check at the next resample."""
        for k in np.unique(np.asarray(slots, dtype=np.int64)).tolist():
            kernels.mark_dirty(self._dirty, self._written, self._dirty_list, self._n_dirty, k)

    def write_landmarks(
        self, rows: IntArray, slots: IntArray, mean: FloatArray, cov: FloatArray
    ) -> None:
        """Store updated landmarks (each (row, slot) once) and count the observation."""
        flat = self._flat(rows, slots)
        self._mu.reshape(-1, 2)[flat] = mean
        self._sigma.reshape(-1, 2, 2)[flat] = cov
        self._n_obs.reshape(-1)[flat] += 1
        self._touch(slots)
        if self._grid is not None:
            self._grid.register(slots, mean)

    def append_landmarks(self, rows: IntArray, mean: FloatArray, cov: FloatArray) -> IntArray:
        """Add one new landmark to each of ``rows`` (distinct); returns the new slots."""
        slots = self._count[rows].copy()
        if slots.size:
            self.ensure_capacity(int(slots.max()) + 1)
        flat = self._flat(rows, slots)
        self._mu.reshape(-1, 2)[flat] = mean
        self._sigma.reshape(-1, 2, 2)[flat] = cov
        self._n_obs.reshape(-1)[flat] = 1
        self._exist.reshape(-1)[flat] = 0.0
        self._count[rows] += 1
        self._touch(slots)
        if self._grid is not None:
            self._grid.register(slots, mean)
        return slots

    def append_known(self, landmark_id: int, mean: FloatArray, cov: FloatArray) -> int:
        """Known correspondence: add landmark ``landmark_id`` to every particle.

        ``mean`` (M, 2) and ``cov`` (M, 2, 2) hold each particle's initial estimate. The slot
        is the same for all particles and is recorded in :attr:`slot_of_id`.
        """
        if landmark_id in self.slot_of_id:
            raise ValueError(f"landmark id {landmark_id} already has slot "
                             f"{self.slot_of_id[landmark_id]}")
        rows = np.arange(self._n)
        slots = self.append_landmarks(rows, mean, cov)
        slot = int(slots[0])
        self.register_known_slot(int(landmark_id), slot)
        return slot

    def register_known_slot(self, landmark_id: int, slot: int) -> None:
        """Known correspondence: record that ``landmark_id`` lives in ``slot``."""
        self.slot_of_id[landmark_id] = slot
        self._id_of_slot.append(landmark_id)
        if 2 * len(self._id_of_slot) > self.id_table.shape[0]:
            table = kernels.new_grid(2 * self.id_table.shape[0])
            kernels.grid_rehash(self.id_table, table)
            self.id_table = table
            self.layout += 1
        kernels.table_put(self.id_table, landmark_id, slot)

    def preload(self, means: FloatArray, covs: FloatArray, ids: IntArray | None = None) -> None:
        """Give every particle the same initial map (an empty set only).

        Used to localise in a known map and to benchmark at a given map size.
        """
        if self._count.any():
            raise ValueError("preload needs particles without landmarks")
        k = means.shape[0]
        self.ensure_capacity(k)
        self._mu[:, :k] = means
        self._sigma[:, :k] = covs
        self._n_obs[:, :k] = 1
        self._exist[:, :k] = math.inf  # a given map is certain: never removed
        self._count[:] = k
        if ids is not None:
            for slot, lid in enumerate(np.asarray(ids).tolist()):
                self.register_known_slot(int(lid), slot)
        if self._grid is not None:
            self._grid.register(np.arange(k), means)

    # -- resampling -----------------------------------------------------------------------

    def resample(self, indices: ArrayLike) -> None:
        """Replace the particles by copies of ``indices`` (P,) (P may differ from M).

        Every row ends up holding its own copy of its ancestor's map; see the module
        docstring for why only dirty slots are physically copied
        (:func:`.kernels.resample_particles`). Weights become uniform.
        """
        idx = np.asarray(indices, dtype=np.int64)
        p = int(idx.shape[0])
        if idx.ndim != 1 or p < 1 or idx.min() < 0 or idx.max() >= self._n:
            raise ValueError(
                f"indices must be a non-empty 1-D array of particle indices in [0, {self._n}), "
                f"got {idx!r}"
            )
        self.resample_checked(idx)

    def resample_checked(self, idx: IntArray) -> None:
        """:meth:`resample` of indices already known to be valid."""
        p = int(idx.shape[0])
        if p > self.row_capacity:
            self._grow_rows(p)
        kernels.resample_particles(idx, p, self._poses, self._count, self._mu, self._sigma,
                                   self._n_obs, self._dirty, self._written, self._dirty_list,
                                   self._n_dirty, self._resamples, self._exist)
        self._resampled(p)

    def resample_systematic(self, weights: FloatArray, n_out: int, u: float,
                            idx: IntArray) -> None:
        """Low-variance resampling to ``n_out`` particles with the uniform draw ``u``
        (:func:`.kernels.next_generation`); ``idx`` (n_out,) receives the ancestors."""
        if n_out > self.row_capacity:
            self._grow_rows(n_out)
        kernels.next_generation(weights, self._n, n_out, u, idx, self._poses, self._count,
                                self._mu, self._sigma, self._n_obs, self._dirty, self._written,
                                self._dirty_list, self._n_dirty, self._resamples, self._exist)
        self._resampled(n_out)

    def set_population(self, p: int) -> None:
        """The kernels resampled the rows in place to ``p`` particles."""
        if p != self._n:
            self._n = p
            self._refresh_views()

    def _resampled(self, p: int) -> None:
        changed = p != self._n
        self._n = p
        self._log_w[:] = -math.log(p)
        if changed:
            self._refresh_views()

    def _grow_rows(self, rows: int) -> None:
        extra = rows - self.row_capacity
        # New rows copy row 0; clean columns stay equal, dirty ones are copied anyway.
        self._poses = np.concatenate([self._poses, np.repeat(self._poses[:1], extra, 0)])
        self._log_w = np.concatenate([self._log_w, np.repeat(self._log_w[:1], extra, 0)])
        self._count = np.concatenate([self._count, np.repeat(self._count[:1], extra, 0)])
        self._mu = np.concatenate([self._mu, np.repeat(self._mu[:1], extra, 0)])
        self._sigma = np.concatenate([self._sigma, np.repeat(self._sigma[:1], extra, 0)])
        self._n_obs = np.concatenate([self._n_obs, np.repeat(self._n_obs[:1], extra, 0)])
        self._exist = np.concatenate([self._exist, np.repeat(self._exist[:1], extra, 0)])
        self.layout += 1
        self._refresh_views()
