"""FastSLAM 1.0, FastSLAM 2.0, CESLAM and ACSLAM: one compiled step, four sets of flags.

All four share :class:`SLAMFilter`: the particle set (:mod:`.particles`), input checks, and
the step kernels of :mod:`.kernels` (one numba function per equation group). What differs:

=============  ==============================  ===================  ====================
filter         proposal                        landmarks evaluated  population
=============  ==============================  ===================  ====================
FastSLAM 1.0   Eq. 3 (odometry sample)         all                  fixed
FastSLAM 2.0   sample of Eq. 8-9               all                  fixed
CESLAM         sample of Eq. 8-9               inside the gate      fixed
ACSLAM         Eq. 3, refined by Eq. 8-9 mean  inside the gate      Eq. 14-16
=============  ==============================  ===================  ====================

**A step** ``step(odometry, ranges, bearings, ids=None)`` is one compiled call,
:func:`.kernels.filter_step`, on the filter's :class:`.kernels.FilterState` (its arrays,
constants and generator as one argument: see docs/reference/filters.md, "A step called
from Python"); per particle (:func:`.kernels.step_unknown`, :func:`.kernels.step_known`):

1. Predict from the odometry increment (Eq. 3). FastSLAM 2.0 / CESLAM keep the noise-free
   prediction as the mean of a pose Gaussian with the motion covariance; FastSLAM 1.0 /
   ACSLAM sample Eq. 3 (ACSLAM keeps the motion covariance as the prior of its refinement).
2. Unknown correspondence: the candidate landmarks are all of the particle's landmarks
   (FastSLAM 1.0 / 2.0), or for CESLAM / ACSLAM the slots the spatial index (:mod:`.grid`)
   finds near the sensor footprint, each tested against the gate (Eq. 4 from the predicted
   pose inside ``max_range`` and the FOV, widened to the step's largest measured range and
   bearing plus ``gate_range_margin`` / ``gate_bearing_margin``) BEFORE any Eq. 4-7
   arithmetic: a pair outside the gate costs one gate test and nothing else, at every map
   size. Eq. 4-7, the Mahalanobis distance^2 and log Eq. 5 of every observation are
   evaluated on the pairs left. A pair may match only inside the chi-square gate
   (``SLAMParams.gate_probability``, 2 dof) and above p0; the step's matches are the
   one-to-one assignment (no landmark gets two observations of a step) with the largest
   joint likelihood, solved exactly per particle (:func:`.kernels.associate_eq5`). An
   unmatched observation makes a new landmark when its distance^2 to every landmark
   evaluated exceeds ``SLAMParams.new_landmark_d2``; otherwise it is rejected as an
   outlier and changes no landmark (docs/paper-reading.md: the paper states the p0 rule
   backwards).
   Known correspondence: the id selects the slot; observations are taken one at a time.
3. FastSLAM 2.0 / CESLAM / ACSLAM refine the pose by the matched observations (Eq. 8-9 one
   after the other; with unknown correspondence linearised at the predicted pose, with
   known correspondence at the current refined mean). FastSLAM 2.0 / CESLAM draw the pose
   from the refined Gaussian; ACSLAM's pose is the refined mean.
4. "After updating the pose of particles, landmarks are updated": Eq. 11-13 for every
   matched landmark and a new landmark per new-landmark observation, from the final pose.
5. On a step with observations: ESS (Eq. 14-15) and low-variance resampling, to M particles
   (fixed filters; every such step by default, see ``SLAMParams.resample_ess_ratio``) or to
   the Eq. 16 population P (ACSLAM). A step without observations leaves the weights alone.

The covariance used for association and weight is Eq. 6's ``V`` for FastSLAM 1.0 and ACSLAM
(the pose is a sample of Eq. 3; for ACSLAM this is Eq. 5-6 as the paper prints them), and
``V + H_s Sigma_s H_s^T`` for FastSLAM 2.0 / CESLAM (the weight "that includes the motion
noise"; with several matches, the product of each match's likelihood given the earlier
ones). ``SLAMParams.acslam_association_pose_term`` (on in the MRCLAM preset) gives ACSLAM
``V + H_s Sigma_s H_s^T`` too, with ``Sigma_s`` the motion covariance that is the prior of
its refinement. With known correspondence every refining filter, ACSLAM included, weighs
with the pose term. An unmatched observation (new landmark or rejected outlier) contributes ``p0``
to the weight.

**Reading of ACSLAM** (Section 3): "particles are predicted only by odometry readings, and
are updated only when an expected measurement has a maximum likelihood". Each particle is
drawn from the odometry motion model (Eq. 3), with the motion covariance as its pose prior;
its observations are associated by Eq. 4-6 from that draw; the observations whose
maximum-likelihood landmark passes p0 refine the pose to the MEAN of Eq. 8-9 (no second
draw: the only randomness is the odometry), and those landmarks are updated (Eq. 11-13)
from the refined pose; the population of the next generation is P of Eq. 16.

**Randomness**: per step the filter draws, from the ``numpy.random.Generator`` it was given,
the Eq. 3 noise (M, 3) (FastSLAM 1.0 / ACSLAM, when the motion noise is not zero), the
proposal draw (M, 3) (FastSLAM 2.0 / CESLAM) and, when it resamples, one uniform, in that
order (inside :func:`.kernels.filter_step`, after the input checks); the equation kernels
take these draws. A seeded run is therefore the same bit for bit in every process.

**Operation counts** (:attr:`SLAMFilter.operation_counts`): pairs on which Eq. 4-7 were
evaluated, gate tests, particle-steps and landmark updates since :meth:`SLAMFilter.reset`.

**Estimates**: ``best_pose()`` is the particle with the largest importance weight of the
last update (tracked through resampling), ``mean_pose()`` the weighted mean (heading by the
circular mean), ``landmark_map()`` the map of the best particle.

Degenerate input never gives NaN: an empty scan only predicts; observations closer than
``min_range`` are dropped; predicted ranges are clamped away from zero; if every weight
underflows the weights are reset to uniform (:func:`.kernels.normalise_weights`).

:mod:`.reference` holds the same four filters written per particle in matrix form; the
tests use it as the oracle of these kernels.
"""

from __future__ import annotations

import logging
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from acslam_gym.angles import circular_mean

from . import kernels
from .grid import SlotGrid
from .params import SLAMParams
from .particles import ParticleSet
from .types import FloatArray, IntArray

logger = logging.getLogger(__name__)

_NO_IDS = np.zeros(0, dtype=np.int64)


_F64, _I64 = np.dtype(np.float64), np.dtype(np.int64)


def _as_float_array(name: str, value: ArrayLike, shape_text: str) -> np.ndarray:
    if type(value) is np.ndarray and (value.dtype is _F64 or value.dtype == _F64):
        return value
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {shape_text}, "
                         f"got {value!r}") from exc


def validate_pose(pose: ArrayLike, name: str = "initial_pose") -> FloatArray:
    """A finite (x, y, theta) pose as a (3,) array, or ValueError naming it."""
    arr = _as_float_array(name, pose, "(3,)")
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) (x, y, theta), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _validate_ids(ids: ArrayLike | None, shape: tuple[int, ...]) -> IntArray:
    if type(ids) is np.ndarray and ids.dtype is _I64 and ids.shape == shape:
        return ids  # the common case: no numpy call
    if ids is None:
        raise ValueError(
            f"ids of shape {shape} are required with known_correspondence=True, got None"
        )
    raw = np.asarray(ids)
    if (raw.dtype is _I64 or raw.dtype == _I64) and raw.shape == shape:
        return raw
    if raw.shape != shape:
        raise ValueError(f"ids must have the shape of ranges {shape}, got shape {raw.shape}")
    if raw.size and not np.issubdtype(raw.dtype, np.integer):
        ok = np.issubdtype(raw.dtype, np.floating) and bool(
            np.isfinite(raw).all() and (raw == np.round(raw)).all())
        if not ok:
            raise ValueError(f"ids must be integers, got {raw.tolist()}")
    return raw.astype(np.int64)


def _shaped_inputs(
    odometry: ArrayLike, ranges: ArrayLike, bearings: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    if (type(odometry) is np.ndarray and type(ranges) is np.ndarray
            and type(bearings) is np.ndarray and odometry.dtype is _F64
            and ranges.dtype is _F64 and bearings.dtype is _F64 and odometry.shape == (3,)
            and ranges.ndim == 1 and bearings.shape == ranges.shape):
        return odometry, ranges, bearings  # the common case: no numpy call
    odo = _as_float_array("odometry", odometry, "(3,)")
    if odo.shape != (3,):
        raise ValueError(
            f"odometry must have shape (3,) (dx, dy, dtheta), got shape {odo.shape}"
        )
    r = _as_float_array("ranges", ranges, "(J,)")
    b = _as_float_array("bearings", bearings, "(J,)")
    if r.ndim != 1:
        raise ValueError(f"ranges must have shape (J,), got shape {r.shape}")
    if b.shape != r.shape:
        raise ValueError(
            f"bearings must have the shape of ranges {r.shape}, got shape {b.shape}"
        )
    return odo, r, b


def _behaved(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """The arrays, each copied to a C-contiguous, aligned, writable one if it is not (a
    strided view, say): the layout of the compiled step's one signature, so no other input
    layout compiles a specialisation of :func:`.kernels.filter_step` of its own."""
    return tuple(a if a.flags.carray else a.copy() for a in arrays)


def _raise_input_error(code: int, odo: FloatArray, r: FloatArray, b: FloatArray) -> None:
    what = {kernels.BAD_ODOMETRY: f"odometry must be finite, got {odo.tolist()}",
            kernels.BAD_RANGE: f"ranges must be finite, got {r.tolist()}",
            kernels.BAD_BEARING: f"bearings must be finite, got {b.tolist()}",
            kernels.NEGATIVE_RANGE: f"ranges must be >= 0, got {r.tolist()}"}
    raise ValueError(what[code])


def validate_step_inputs(
    odometry: ArrayLike,
    ranges: ArrayLike,
    bearings: ArrayLike,
    ids: ArrayLike | None,
    known_correspondence: bool,
) -> tuple[FloatArray, FloatArray, IntArray | None]:
    """Checked (odometry (3,), measurements (J, 2), ids (J,) or None); ValueError naming the
    bad value and the expected shape otherwise."""
    odo, r, b = _shaped_inputs(odometry, ranges, bearings)
    z = np.empty((r.shape[0], 2))
    kept = np.empty(r.shape[0], dtype=np.int64)
    n = kernels.select_observations(odo, r, b, -1.0, 0.0, 0.0, False, z, kept)
    if n < 0:
        _raise_input_error(-n, odo, r, b)
    id_arr = _validate_ids(ids, r.shape) if known_correspondence else None
    return odo, z, id_arr


class SLAMFilter:
    """Common machinery of the FastSLAM family. Use a subclass or :func:`make_filter`."""

    name: ClassVar[str] = "base"
    #: Only landmarks inside the gate (predicted range and FOV) are evaluated.
    gated: ClassVar[bool] = False
    #: Eq. 3 is sampled (FastSLAM 1.0, ACSLAM); otherwise its mean is the proposal's prior.
    samples_motion: ClassVar[bool] = False
    #: Refine the pose Gaussian by each matched measurement (Eq. 8-9).
    refines_pose: ClassVar[bool] = False
    #: Draw the pose from the refined Gaussian (FastSLAM 2.0 / CESLAM); else take its mean.
    samples_refined_pose: ClassVar[bool] = False
    #: Associate and weigh with ``V + H_s Sigma_s H_s^T`` (FastSLAM 2.0 / CESLAM: the
    #: innovation covariance "that includes the motion noise") instead of Eq. 6's V.
    association_pose_term: ClassVar[bool] = False
    #: The next population is P of Eq. 16 (ACSLAM); otherwise the filter keeps M particles.
    adapts_population: ClassVar[bool] = False

    def __init__(
        self,
        params: SLAMParams | None = None,
        rng: np.random.Generator | None = None,
        initial_pose: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        self.params = params if params is not None else SLAMParams()
        self._rng = rng if rng is not None else np.random.default_rng()
        p = self.params
        self._motion_base = p.motion_variances
        self._motion_per_m = p.motion_variances_per_m
        self._motion_per_rad = p.motion_variances_per_rad
        self._scaled_motion = bool(p.scaled_motion_noise)
        self._motion_var = self._motion_base.copy()  # this step's (motion_variances_eq3)
        self._motion_sd = np.sqrt(self._motion_var)
        self._draw_motion = self.samples_motion and bool(
            (self._motion_base > 0.0).any() or self._scaled_motion)
        self._r00, self._r11 = float(p.var_range), float(p.var_bearing)
        self._log_p0 = float(p.log_p0)
        self._gate_d2 = float(p.association_d2)
        self._known_gate_d2 = float(p.known_gate_d2)
        self._new_d2 = float(p.new_landmark_d2)
        #: the constant arguments of the step kernels, in their order
        self._select_args = (float(p.min_range), float(p.max_range), 0.5 * float(p.fov),
                             bool(p.drop_edge_observations))
        self._pose_term = self._association_uses_pose_term()
        self._model_args = (
            self.samples_motion, self.refines_pose, self.samples_refined_pose,
            self._pose_term, self.gated, self._r00, self._r11, self._log_p0,
            self._gate_d2, self._known_gate_d2, self._new_d2, bool(p.landmark_existence),
            float(p.existence_hit), float(p.existence_miss), float(p.existence_remove),
            float(p.existence_max), float(p.existence_decay), float(p.view_range),
            float(p.view_half_fov), float(p.gate_range), float(p.gate_half_fov),
            float(p.gate_range_margin), float(p.gate_bearing_margin))
        self.reset(initial_pose)

    def _association_uses_pose_term(self) -> bool:
        """Whether association and weight (unknown correspondence) use ``V + H_s Sigma_s
        H_s^T`` (:attr:`association_pose_term`) rather than Eq. 6's V."""
        return self.association_pose_term

    # -- life cycle ---------------------------------------------------------------------

    def _initial_population(self) -> int:
        return self.params.n_particles

    def _row_capacity(self) -> int:
        return self._initial_population()

    def reset(
        self, initial_pose: ArrayLike = (0.0, 0.0, 0.0), rng: np.random.Generator | None = None
    ) -> None:
        """Start over: all particles at ``initial_pose``, no landmarks, uniform weights."""
        pose = validate_pose(initial_pose)
        if rng is not None:
            self._rng = rng
        p = self.params
        use_grid = self.gated and not p.known_correspondence
        n = self._initial_population()
        self._ps = ParticleSet(
            n,
            pose,
            capacity=p.initial_capacity,
            row_capacity=self._row_capacity(),
            grid=SlotGrid(p.cell_size) if use_grid else None,
        )
        # a grid the kernels can be handed when the filter is not gated (never read)
        self._grid = self._ps.grid_index() if use_grid else _unused_grid()
        #: log-weight increments since the last resampling, per row (best_index)
        self._score = np.zeros(max(self._ps.row_capacity, p.m_max))
        self._ess = float(n)
        self._counters = np.zeros(4, dtype=np.int64)
        self._observation_buffers(16)
        self._allocate_scratch()

    def _observation_buffers(self, size: int) -> None:
        """The step's observation buffers, for up to ``size`` observations."""
        self._packed = None  # the arrays change: FilterState is made again
        self._z = np.empty((size, 2))
        self._kept = np.empty(size, dtype=np.int64)
        self._slots = np.empty(size, dtype=np.int64)
        self._weigh_new = np.empty(size, dtype=np.bool_)
        self._create = np.empty(size, dtype=np.bool_)

    def preload_map(
        self, means: ArrayLike, covariances: ArrayLike | None = None, ids: ArrayLike | None = None
    ) -> None:
        """Give every particle the same map (after :meth:`reset`, before any landmark).

        ``means`` (K, 2); ``covariances`` (K, 2, 2), default R-sized (1e-4 m^2 each axis).
        With known correspondence ``ids`` (K,) name the landmarks.
        """
        mu = np.asarray(means, dtype=np.float64)
        if mu.ndim != 2 or mu.shape[1] != 2 or not np.isfinite(mu).all():
            raise ValueError(f"means must be a finite array of shape (K, 2), got shape {mu.shape}")
        k = mu.shape[0]
        if covariances is None:
            cov = np.tile(np.eye(2) * self.params.var_range, (k, 1, 1))
        else:
            cov = np.asarray(covariances, dtype=np.float64)
            if cov.shape != (k, 2, 2) or not np.isfinite(cov).all():
                raise ValueError(
                    f"covariances must be finite with shape {(k, 2, 2)}, got shape {cov.shape}"
                )
        id_arr = None
        if self.params.known_correspondence:
            if ids is None:
                raise ValueError(f"ids of shape ({k},) are required with known correspondence")
            id_arr = np.asarray(ids, dtype=np.int64)
            if id_arr.shape != (k,) or np.unique(id_arr).size != k:
                raise ValueError(f"ids must be {k} distinct integers, got {id_arr!r}")
        self._ps.preload(mu, cov, id_arr)

    @property
    def operation_counts(self) -> dict[str, int]:
        """Operations since :meth:`reset`: ``pair_evaluations`` (particle, landmark) pairs
        on which Eq. 4-7 were evaluated for association / weighting, ``gate_tests``
        (CESLAM / ACSLAM), ``particle_steps`` and ``landmark_updates`` (Eq. 11-13)."""
        return dict(zip(kernels.COUNTER_NAMES, self._counters.tolist(), strict=True))

    def _allocate_scratch(self) -> None:
        self._packed = None  # the arrays change: FilterState is made again
        rows = self._ps.row_capacity
        self._pose_cov = np.zeros((rows, 3, 3))
        self._lw_norm = np.zeros(rows)
        self._w_norm = np.zeros(rows)
        self._idx = np.zeros(max(rows, self.params.m_max), dtype=np.int64)
        self._eps_motion = np.empty((max(rows, self.params.m_max), 3))
        self._eps_pose = np.empty((max(rows, self.params.m_max), 3))
        #: every step with observations resamples (so its uniform draw is made up front)
        self._always_resamples = self.adapts_population or self.params.resample_ess_ratio >= 1.0
        self._population_args = (int(self.params.m_min), int(self.params.m_max))

    # -- public state -------------------------------------------------------------------

    @property
    def particles(self) -> ParticleSet:
        return self._ps

    @property
    def n_particles(self) -> int:
        return self._ps.n

    @property
    def ess(self) -> float:
        """ESS (Eq. 14-15) of the importance weights of the last step, before resampling."""
        return self._ess

    @property
    def weights(self) -> FloatArray:
        """Current normalised weights (uniform right after resampling)."""
        n = self._ps.n
        lw, w = np.empty(n), np.empty(n)
        kernels.normalise_weights(self._ps.log_weights, n, lw, w)
        return w

    @property
    def poses(self) -> FloatArray:
        return self._ps.poses

    @property
    def scores(self) -> FloatArray:
        """Per particle row, the log-weight increments since the last resampling (the
        criterion of :attr:`best_index`; rows ``0..n_particles-1`` are the particles).
        The filter's own array, for compiled readers: do not write to it."""
        return self._score

    @property
    def best_index(self) -> int:
        """Particle with the largest importance weight of the last update."""
        return kernels.best_particle(self._score, self._ps.n)

    def best_pose(self) -> FloatArray:
        return self._ps.poses[self.best_index].copy()

    def mean_pose(self) -> FloatArray:
        """Weighted mean pose; the heading is the weighted circular mean."""
        w = self.weights
        poses = self._ps.poses
        xy = w @ poses[:, :2]
        return np.array([xy[0], xy[1], circular_mean(poses[:, 2], w)])

    def landmark_map(self) -> tuple[FloatArray, FloatArray]:
        """Means (K, 2) and covariances (K, 2, 2) of the best particle's landmarks."""
        best = self.best_index
        k = int(self._ps.counts[best])
        return (self._ps.means[best, :k].copy(), self._ps.covariances[best, :k].copy())

    def landmark_means(self) -> FloatArray:
        """Means (K, 2) of the best particle's landmarks (:meth:`landmark_map` without the
        covariances)."""
        best = self.best_index
        return self._ps.means[best, : int(self._ps.counts[best])].copy()

    def landmark_ids(self) -> IntArray:
        """Known correspondence: the id of each row of :meth:`landmark_map` (else empty)."""
        return self._ps.id_of_slot

    # -- the step -------------------------------------------------------------------------

    def step(
        self,
        odometry: ArrayLike,
        ranges: ArrayLike = (),
        bearings: ArrayLike = (),
        ids: ArrayLike | None = None,
    ) -> None:
        """Advance by one odometry increment (3,) and the step's J observations (J,).

        ``ids`` (J,) are the landmark ids; they are required with known correspondence and
        ignored otherwise.
        """
        odo, r, b = _behaved(*_shaped_inputs(odometry, ranges, bearings))
        n_in = r.shape[0]
        if n_in > self._z.shape[0]:
            self._observation_buffers(2 * n_in)
        id_arr = _NO_IDS
        if self.params.known_correspondence:
            try:
                id_arr = _validate_ids(ids, r.shape)
            except ValueError:
                self._check_observations(odo, r, b)  # a bad observation is reported first
                raise
            (id_arr,) = _behaved(id_arr)
        ps = self._ps
        n = ps.n
        if n > self._eps_motion.shape[0]:
            self._allocate_scratch()
        while True:  # one call; again after growing the arrays if the step needs room
            state = self._state()
            # the entry point of the compiled signature (C-contiguous arrays): no typing
            code, n_z, ess, n_next, n_new = self._entry(state, n, odo, r, b, id_arr)
            if code == kernels.STEP_DONE:
                break
            if code < 0:
                _raise_input_error(-code, odo, r, b)
            self._make_room(n_z, n_new)
        if n_z < n_in:
            logger.debug("dropping %d observations (closer than min_range or at the scan "
                         "edge)", n_in - n_z)
        self._ess = ess
        ps.set_population(n_next)
        if n_new:
            for j in np.flatnonzero(self._create[:n_z]).tolist():
                ps.register_known_slot(int(id_arr[self._kept[j]]), int(self._slots[j]))
        if n_z and not self._always_resamples:
            self._next_generation()

    def _check_observations(self, odo: FloatArray, r: FloatArray, b: FloatArray) -> None:
        """ValueError naming a non-finite or negative input, if there is one."""
        n_z = kernels.select_observations(odo, r, b, *self._select_args, self._z, self._kept)
        if n_z < 0:
            _raise_input_error(-n_z, odo, r, b)

    def _state(self) -> kernels.FilterState:
        """The filter's arrays, constants and generator as one argument of
        :func:`.kernels.filter_step`, made again after any array was reallocated (or the
        generator replaced); it makes the step's scratch (:func:`.kernels.step_scratch`) for
        the arrays' capacity."""
        key = (self._ps.layout, self._grid.layout, self._rng)
        if self._packed is None or self._packed_key != key:
            ps, grid = self._ps, self._grid
            self._packed = kernels.filter_state(
                *ps.state(), ps.id_table, self._score, self._z, self._kept, self._slots,
                self._weigh_new, self._create, self._motion_var, self._motion_sd,
                self._motion_base, self._motion_per_m, self._motion_per_rad,
                self._eps_motion, self._eps_pose, grid.head, grid.entry_slot, grid.entry_next,
                grid.n_entries, self._pose_cov, self._counters, self._lw_norm, self._w_norm,
                self._idx, ps._resamples, self._rng, self.params.known_correspondence,
                *self._select_args, self._scaled_motion, self._draw_motion,
                *self._model_args, grid.cell, self._always_resamples, self.adapts_population,
                *self._population_args)
            self._packed_key = key
            self._entry = kernels.filter_step_for_c_arrays()
        return self._packed

    def _make_room(self, n_z: int, n_new: int) -> None:
        """Grow the landmark slots (and the spatial index) for a step of ``n_z``
        observations, ``n_new`` of them new ids (known correspondence)."""
        ps = self._ps
        if self.params.known_correspondence:
            ps.ensure_capacity(int(ps.counts[0]) + n_new)
            return
        ps.ensure_capacity(ps.max_count + n_z)
        if self.gated:
            self._grid.reserve(2 * ps.n * n_z)

    def filter_log(
        self,
        odometry: FloatArray,
        offsets: IntArray,
        ranges: FloatArray,
        bearings: FloatArray,
        ids: IntArray | None,
        best: FloatArray,
        mean: FloatArray,
        n_particles: IntArray,
        ess: FloatArray,
    ) -> None:
        """Filter a whole recorded log: step t applies ``odometry[t]`` (T, 3) and the
        observations ``offsets[t]..offsets[t + 1]`` of the flat ``ranges`` / ``bearings`` /
        ``ids`` (N,). The same as calling :meth:`step` T times (the same kernels and the same
        draws from the filter's generator, so the same particles bit for bit), but run in
        one compiled loop (:func:`.kernels.filter_log`), so there is no per-step Python.

        Per step t the estimates go into ``best[t + 1]`` and ``mean[t + 1]`` (the
        :meth:`best_pose` and :meth:`mean_pose` after the step), ``n_particles[t]`` and
        ``ess[t]``. Before a step that needs more landmark slots (or spatial-index entries)
        than are allocated the arrays are grown and the compiled loop goes on from that
        step; with known correspondence that step is run by :meth:`step` (which grows them
        and registers its ids) and the loop goes on from the next one.
        """
        p = self.params
        odo = np.ascontiguousarray(odometry, dtype=np.float64)
        off = np.ascontiguousarray(offsets, dtype=np.int64)
        r = np.ascontiguousarray(ranges, dtype=np.float64)
        b = np.ascontiguousarray(bearings, dtype=np.float64)
        t_total = odo.shape[0]
        if odo.ndim != 2 or odo.shape[1] != 3:
            raise ValueError(f"odometry must have shape (T, 3), got shape {odo.shape}")
        if off.shape != (t_total + 1,) or off[0] != 0 or off[-1] != r.shape[0] or (
                np.diff(off) < 0).any():
            raise ValueError(f"offsets must be {t_total + 1} non-decreasing indices from 0 to "
                             f"{r.shape[0]}, got {off!r}")
        if r.ndim != 1 or b.shape != r.shape:
            raise ValueError(f"ranges and bearings must have the same shape (N,), got "
                             f"{r.shape} and {b.shape}")
        known = p.known_correspondence
        ps = self._ps
        if known:
            slot, weigh_new, create, created = self._log_slots(off, r, b, ids)
            ps.ensure_capacity(int(ps.counts[0]) + len(created))
        else:
            slot = np.zeros(0, dtype=np.int64)
            weigh_new = create = np.zeros(0, dtype=np.bool_)
            created = []
        n_registered = 0
        width = max(int(np.diff(off).max(initial=0)), 1)
        if width > self._z.shape[0]:
            self._observation_buffers(2 * width)
        t = 0
        while t < t_total:
            grid = self._grid
            state = ps.state()
            work = kernels.step_scratch(state[3].shape[1], self._z.shape[0])
            t, code, n, self._ess = kernels.filter_log(
                self._rng, t, t_total, odo, off, r, b, slot, weigh_new, create, known,
                *state, self._score, ps.n, self._z, self._kept, self._slots,
                self._weigh_new, self._create,
                p.min_range, p.max_range, 0.5 * p.fov, p.drop_edge_observations,
                self._motion_var, self._motion_sd, self._scaled_motion, self._motion_base,
                self._motion_per_m, self._motion_per_rad, self._eps_motion, self._eps_pose,
                self._draw_motion,
                self.samples_motion, self.refines_pose, self.samples_refined_pose,
                self._pose_term, self.gated, self._r00, self._r11, self._log_p0,
                self._gate_d2, self._known_gate_d2, self._new_d2, p.landmark_existence,
                p.existence_hit, p.existence_miss, p.existence_remove, p.existence_max,
                p.existence_decay, p.view_range, p.view_half_fov,
                p.gate_range, p.gate_half_fov, p.gate_range_margin, p.gate_bearing_margin,
                grid.head, grid.entry_slot, grid.entry_next, grid.n_entries, grid.cell,
                self._pose_cov, self._counters, self._lw_norm, self._w_norm,
                self.adapts_population, p.m_min, p.m_max, self._idx, ps._resamples,
                self._always_resamples, p.resample_ess_ratio, best, mean, n_particles, ess,
                work)
            ps.set_population(n)
            while n_registered < len(created) and created[n_registered][0] < t:
                ps.register_known_slot(created[n_registered][1], created[n_registered][2])
                n_registered += 1
            if code < 0:
                a, e = off[t], off[t + 1]
                _raise_input_error(-code, odo[t], r[a:e], b[a:e])
            if code == kernels.LOG_NEEDS_ROOM and not known:
                # grow for the step's observations (at least those it keeps) and go on
                # from step t in the compiled loop
                self._make_room(int(off[t + 1] - off[t]), 0)
                continue
            if code == kernels.LOG_NEEDS_ROOM:
                a, e = off[t], off[t + 1]
                self.step(odo[t], r[a:e], b[a:e], None if ids is None else ids[a:e])
                while n_registered < len(created) and created[n_registered][0] <= t:
                    n_registered += 1  # step() registered them
                best[t + 1], mean[t + 1] = self.best_pose(), self.mean_pose()
                n_particles[t], ess[t] = self.n_particles, self._ess
                t += 1

    def _log_slots(self, offsets: IntArray, ranges: FloatArray, bearings: FloatArray,
                   ids: IntArray | None) -> tuple[IntArray, np.ndarray, np.ndarray, list]:
        """Known correspondence over a flat log: per observation the slot its id selects,
        whether the id is not in the map at the start of its step (weighed with p0) and
        whether it is its first sighting there (created), as :meth:`step` decides
        them step by step (-1 / False for an observation :meth:`step` drops); and the
        (step, id, slot) of every id created, in order."""
        p = self.params
        n_obs = ranges.shape[0]
        id_arr = _validate_ids(ids, (n_obs,))
        drop = ranges < p.min_range
        if p.drop_edge_observations:
            drop |= (ranges > p.max_range) | (np.abs(bearings) > 0.5 * p.fov)
        slot = np.full(n_obs, -1, dtype=np.int64)
        weigh_new = np.zeros(n_obs, dtype=np.bool_)
        create = np.zeros(n_obs, dtype=np.bool_)
        known = dict(self._ps.slot_of_id)
        next_slot = int(self._ps.counts[0])
        created: list[tuple[int, int, int]] = []
        id_list, drop_list = id_arr.tolist(), drop.tolist()
        for t in range(offsets.shape[0] - 1):
            new_ids: dict[int, int] = {}
            for i in range(int(offsets[t]), int(offsets[t + 1])):
                if drop_list[i]:
                    continue
                lid = id_list[i]
                s = known.get(lid)
                if s is None:
                    weigh_new[i] = True
                    s = new_ids.get(lid)
                    if s is None:
                        s = new_ids[lid] = next_slot
                        next_slot += 1
                        create[i] = True
                        created.append((t, lid, s))
                slot[i] = s
            known.update(new_ids)
        return slot, weigh_new, create, created

    def _next_generation(self) -> None:
        """After a step with observations of a filter that resamples only when the ESS falls
        below ``resample_ess_ratio * M``: low-variance resampling, or the normalised
        weights."""
        ps = self._ps
        n = ps.n
        lw, w = self._lw_norm, self._w_norm
        if self._ess >= self.params.resample_ess_ratio * n:
            ps.set_log_weights(lw[:n])
            return
        idx = self._idx[:n]
        ps.resample_systematic(w, n, self._rng.random(), idx)
        self._score[:n] = lw[idx]


class FastSLAM1(SLAMFilter):
    """FastSLAM 1.0: odometry proposal (Eq. 3), ML association over all landmarks, landmark
    EKF (Eq. 11-13), weight = Eq. 5 of the associated measurement."""

    name = "fastslam1"
    samples_motion = True


class FastSLAM2(SLAMFilter):
    """FastSLAM 2.0: the proposal uses the measurements. Each particle's pose Gaussian
    (odometry prediction, motion covariance) is refined by every associated measurement
    (Eq. 8-9, sequentially), then SAMPLED; landmarks are updated (Eq. 11-13) or initialised
    at the sampled pose. The weight is Eq. 5 with the innovation covariance including the
    motion noise."""

    name = "fastslam2"
    refines_pose = True
    samples_refined_pose = True
    association_pose_term = True


class CESLAM(FastSLAM2):
    """CESLAM: FastSLAM 2.0 that evaluates only landmarks whose predicted measurement lies
    inside the LRF's range and FOV (gate first, gathered through a spatial index), so its
    cost depends on the landmarks in range and not on the map size."""

    name = "ceslam"
    gated = True


class ACSLAM(CESLAM):
    """ACSLAM: CESLAM whose particles are predicted by odometry only (Eq. 3), refined to the
    Eq. 8-9 mean (no second draw) and landmark-updated (Eq. 11-13) only through the
    maximum-likelihood landmark, with the next population P from the ESS (Eq. 14-16)."""

    name = "acslam"
    samples_motion = True
    samples_refined_pose = False
    association_pose_term = False
    adapts_population = True

    def _association_uses_pose_term(self) -> bool:
        """Eq. 6's V as printed, or with ``SLAMParams.acslam_association_pose_term`` the
        pose term of the step's motion covariance (the prior of its Eq. 8-9 refinement)."""
        return bool(self.params.acslam_association_pose_term)

    def _initial_population(self) -> int:
        p = self.params
        return int(min(max(p.n_particles, p.m_min), p.m_max))

    def _row_capacity(self) -> int:
        return max(self._initial_population(), self.params.m_max)


def _unused_grid() -> SlotGrid:
    return SlotGrid(1.0, capacity=1)


FILTERS: dict[str, type[SLAMFilter]] = {
    cls.name: cls for cls in (FastSLAM1, FastSLAM2, CESLAM, ACSLAM)
}


def make_filter(
    name: str,
    params: SLAMParams | None = None,
    rng: np.random.Generator | None = None,
    initial_pose: ArrayLike = (0.0, 0.0, 0.0),
) -> SLAMFilter:
    """A filter by name: "fastslam1", "fastslam2", "ceslam" or "acslam" (case-insensitive,
    "-", "_" and "." ignored, so "FastSLAM-2.0" works too)."""
    key = name.lower().replace("-", "").replace("_", "").replace(".", "")
    key = {"fastslam10": "fastslam1", "fastslam20": "fastslam2"}.get(key, key)
    if key not in FILTERS:
        raise ValueError(f"unknown filter name {name!r}; expected one of {sorted(FILTERS)}")
    return FILTERS[key](params=params, rng=rng, initial_pose=initial_pose)
