"""FastSLAM 1.0, FastSLAM 2.0, CESLAM and ACSLAM as small compositions of :mod:`.steps`.

All four share :class:`SLAMFilter`: the particle set (:mod:`.particles`), input checks,
maximum-likelihood data association, weighting and resampling. What differs:

=============  ==============================  ===================  ====================
filter         proposal                        landmarks evaluated  population
=============  ==============================  ===================  ====================
FastSLAM 1.0   Eq. 3 (odometry sample)         all                  fixed
FastSLAM 2.0   sample of Eq. 8-9               all                  fixed
CESLAM         sample of Eq. 8-9               in range and FOV     fixed
ACSLAM         Eq. 3, refined by Eq. 8-9 mean  in range and FOV     Eq. 14-16
=============  ==============================  ===================  ====================

**A step** ``step(odometry, ranges, bearings, ids=None)``:

1. Predict every particle from the odometry increment (Eq. 3). FastSLAM 2.0 / CESLAM keep
   the deterministic prediction as the mean of a pose Gaussian with the motion covariance;
   FastSLAM 1.0 / ACSLAM sample Eq. 3 (ACSLAM keeps the motion covariance as the prior of
   its refinement).
2. All of the step's J observations together (unknown correspondence): Eq. 4-7 of every
   candidate (particle, landmark) pair are computed once from the predicted poses, and the
   innovations and Eq. 5 of all J observations against them in one broadcast
   (:func:`.steps.pair_terms`, :func:`.steps.pair_innovations`). Each observation takes
   its maximum-likelihood landmark, in observation order and at most one observation per
   landmark and step. FastSLAM 2.0 / CESLAM / ACSLAM then refine the pose by all matched
   observations at once (Eq. 8-9 as one joint Kalman update at the predicted pose,
   :func:`.steps.refine_pose_joint`: the same as applying them one after the other at
   that linearisation point, and a closed 2x2 form when a particle has one match). With
   known correspondence the observations are taken one at a time, each refining the pose
   before the next.
3. FastSLAM 2.0 / CESLAM draw each particle's pose from its refined Gaussian; ACSLAM's pose
   is the refined mean. Then, as the paper orders it ("after updating the pose of particles,
   landmarks are updated"), every matched landmark is updated (Eq. 11-13) and every new one
   initialised from the particle's final pose. A landmark is matched at most once per step,
   so these updates are independent and are applied in one vectorised call (identical to
   applying them one observation at a time; known correspondence with an id repeated in a
   step is applied in order).
4. On a step with observations: ESS (Eq. 14-15) and low-variance resampling, to M particles
   (fixed filters; every such step by default, see ``SLAMParams.resample_ess_ratio``) or
   to the Eq. 16 population P (ACSLAM, every step with observations). A step without
   observations leaves the weights alone, so there is nothing to resample.

The cost of a step is therefore a fixed number of numpy calls on (M, C) and (J, M, C)
arrays, whatever J is; no Python loop runs over particles, landmarks or (except for new
landmarks and the rare case of two observations wanting one landmark) observations.

**Data association** (unknown correspondence): for each particle, the log of Eq. 5 is
computed for its candidate landmarks: all of them (FastSLAM 1.0 / 2.0), or for CESLAM /
ACSLAM only those whose measurement predicted from the step's predicted pose (Eq. 4 with
``s_hat_t``) lies within ``max_range`` and the FOV, plus the gate margins; the others get
likelihood 0. On a large map a spatial index (:mod:`.grid`) gathers the landmarks near the
sensor footprint once per step and Eq. 5-7 are computed on the gated pairs only, so the
cost depends on the landmarks in range and not on the map size; on a map of at most
``_GRID_MIN_SLOTS`` (64) landmarks per particle the gate is applied to the whole (M, C)
block instead (cheaper at that size, same result), and above ``_BLOCK_MAX_PAIRS`` pairs
(many particles) the gated pairs of that block are gathered first (same result again).
If the largest likelihood is below ``p0`` a new landmark is initialised from the
measurement, otherwise the maximum-likelihood landmark is the one observed
(docs/paper-reading.md#data-association-threshold).
With known correspondence the observation's id selects the slot directly.

The covariance used for association and weight is Eq. 6's ``V`` for FastSLAM 1.0 and
ACSLAM (the pose is a sample of Eq. 3; for ACSLAM this is Eq. 5-6 as the paper prints
them), and ``V + H_s Sigma_s H_s^T`` for FastSLAM 2.0 / CESLAM (the weight "that includes
the motion noise"; with several matches, their joint likelihood). With known
correspondence every refining filter, ACSLAM included, weighs with the pose term. A new
landmark contributes ``p0`` to the weight.

**Reading of ACSLAM** (Section 3): "particles are predicted only by odometry readings, and
are updated only when an expected measurement has a maximum likelihood". Each particle is
drawn from the odometry motion model (Eq. 3), with the motion covariance as its pose prior;
its observations are associated by Eq. 4-6 from that draw; the observations whose
maximum-likelihood landmark passes p0 refine the pose to the MEAN of Eq. 8-9 (no second
draw: the only randomness is the odometry), and those landmarks are updated (Eq. 11-13)
from the refined pose; the population of the next generation is P of Eq. 16. The paper
resamples to P every step; its simulated steps all carry observations, and here a step
without any leaves the weights (hence ESS and P) unchanged.

**Estimates**: ``best_pose()`` is the particle with the largest importance weight of the
last update (tracked through resampling), ``mean_pose()`` the weighted mean (heading by the
circular mean), ``landmark_map()`` the map of the best particle.

Degenerate input never gives NaN: an empty scan only predicts; observations closer than
``min_range`` are dropped; predicted ranges are clamped away from zero; if every weight
underflows the weights are reset to uniform (:func:`.steps.normalise_log_weights`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from acslam_gym.angles import circular_mean

from .grid import SlotGrid, sector_bounds
from .params import SLAMParams
from .particles import ParticleSet
from .steps import (
    FloatArray,
    IntArray,
    MeasurementTerms,
    PairTerms,
    compose,
    ekf_update_terms,
    in_sensor_footprint_parts,
    init_landmark,
    isotropic_pose_term,
    low_variance_resample,
    measurement_terms,
    motion_covariance,
    motion_covariance_sqrt,
    normalise_log_weights,
    pair_innovations,
    pair_log_likelihood,
    pair_terms,
    population_size,
    pose_term,
    refine_pose_joint,
    refine_pose_terms,
    sample_gaussian,
    sample_motion,
)

logger = logging.getLogger(__name__)

#: Extra radius (m) and angle (rad) of the grid query beyond the gate, so the candidates are
#: a safe superset of the gated landmarks (the exact gate is applied to them).
_QUERY_SLACK = 0.1
#: Up to this many landmark slots the gated filters test every slot against the gate
#: directly: on small maps that costs less than the grid query (the gated pairs, and so
#: every result, are the same either way).
_GRID_MIN_SLOTS = 64
#: Above this many (particle, slot) pairs a small map's gated pairs are gathered before
#: Eq. 4-7 instead of masked (measured break-even on case1's ~20 landmarks: ~32 particles).
_BLOCK_MAX_PAIRS = 1024


@dataclass
class _Candidates:
    """The landmarks that may be associated this step, as contiguous (M, C) components.

    ``ok`` marks the (particle, candidate) pairs still available: the slot exists in that
    particle and has not been matched earlier in this step. For the gated filters, ``flat``
    lists the pairs inside the gate and ``sub`` holds their components (N,) so each
    observation computes only on them; ``pos`` maps a flat (M, C) pair to its index there.
    """

    slots: IntArray  # (C,)
    lx: FloatArray
    ly: FloatArray
    s00: FloatArray
    s01: FloatArray
    s11: FloatArray
    ok: np.ndarray
    flat: IntArray | None = None
    rows: IntArray | None = None
    sub: tuple[FloatArray, ...] | None = None
    pos: IntArray | None = None

    @classmethod
    def from_arrays(cls, slots: IntArray, mu: FloatArray, sigma: FloatArray,
                    ok: np.ndarray) -> _Candidates:
        """Component views of means (M, C, 2) and covariances (M, C, 2, 2)."""
        return cls(slots, mu[..., 0], mu[..., 1], sigma[..., 0, 0], sigma[..., 0, 1],
                   sigma[..., 1, 1], ok)

    @property
    def size(self) -> int:
        return int(self.slots.shape[0])

    def restrict(self, gate: np.ndarray) -> None:
        """Keep the pairs where ``gate`` (M, C) holds for the per-observation work."""
        flat = np.flatnonzero(gate)
        self.flat = flat
        self.rows = flat // max(self.size, 1)
        self.sub = tuple(a.take(flat) for a in (self.lx, self.ly, self.s00, self.s01,
                                                         self.s11))
        self.pos = np.zeros(gate.size, dtype=np.int64)
        self.pos[flat] = np.arange(flat.size)


def _exclusive_argmax(ll: FloatArray, log_p0: float) -> tuple[IntArray, FloatArray]:
    """Per observation j and particle m of ``ll`` (J, M, C): the column of the largest
    log-likelihood and its value, where a column that passed ``log_p0`` for an earlier
    observation of the same particle is no longer available (one observation per landmark
    and step). Sequential over j only when two observations of a particle want the same
    column (rare); otherwise one argmax. The matches (values >= ``log_p0``) are those of
    taking the observations in order; below ``log_p0`` (a new landmark) the value returned
    may be the unrestricted maximum."""
    n_obs, m, c = ll.shape
    cols = ll.argmax(axis=2)
    best = ll.reshape(-1).take(np.arange(0, n_obs * m * c, c).reshape(n_obs, m) + cols)
    if n_obs > 1:
        key = np.where(best >= log_p0, cols, -1 - np.arange(n_obs)[:, None])
        srt = np.sort(key, axis=0)
        if (srt[1:] == srt[:-1]).any():
            rows = np.arange(m)
            available = np.ones(ll.shape[1:], bool)
            for j in range(n_obs):
                llj = np.where(available, ll[j], -np.inf)
                cols[j] = llj.argmax(axis=1)
                best[j] = llj[rows, cols[j]]
                taken = best[j] >= log_p0
                available[rows[taken], cols[j, taken]] = False
    return cols, best


def _as_float_array(name: str, value: ArrayLike, shape_text: str) -> np.ndarray:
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
    if ids is None:
        raise ValueError(
            f"ids of shape {shape} are required with known_correspondence=True, got None"
        )
    raw = np.asarray(ids)
    if raw.shape != shape:
        raise ValueError(f"ids must have the shape of ranges {shape}, got shape {raw.shape}")
    if raw.size and not np.issubdtype(raw.dtype, np.integer):
        ok = np.issubdtype(raw.dtype, np.floating) and bool(
            np.isfinite(raw).all() and (raw == np.round(raw)).all())
        if not ok:
            raise ValueError(f"ids must be integers, got {raw.tolist()}")
    return raw.astype(np.int64)


def validate_step_inputs(
    odometry: ArrayLike,
    ranges: ArrayLike,
    bearings: ArrayLike,
    ids: ArrayLike | None,
    known_correspondence: bool,
) -> tuple[FloatArray, FloatArray, IntArray | None]:
    """Checked (odometry (3,), measurements (J, 2), ids (J,) or None); ValueError naming the
    bad value and the expected shape otherwise."""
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
    z = np.empty((r.shape[0], 2))
    z[:, 0] = r
    z[:, 1] = b
    if not (np.isfinite(odo).all() and np.isfinite(z).all() and (r >= 0.0).all()):
        if not np.isfinite(odo).all():
            raise ValueError(f"odometry must be finite, got {odo.tolist()}")
        if not np.isfinite(r).all():
            raise ValueError(f"ranges must be finite, got {r.tolist()}")
        if not np.isfinite(b).all():
            raise ValueError(f"bearings must be finite, got {b.tolist()}")
        raise ValueError(f"ranges must be >= 0, got {r.tolist()}")
    id_arr = _validate_ids(ids, r.shape) if known_correspondence else None
    return odo, z, id_arr


class SLAMFilter:
    """Common machinery of the FastSLAM family. Use a subclass or :func:`make_filter`."""

    name: ClassVar[str] = "base"
    #: Only landmarks predicted inside range and FOV are evaluated (CESLAM, ACSLAM).
    gated: ClassVar[bool] = False

    def __init__(
        self,
        params: SLAMParams | None = None,
        rng: np.random.Generator | None = None,
        initial_pose: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        self.params = params if params is not None else SLAMParams()
        self._rng = rng if rng is not None else np.random.default_rng()
        self._motion_var = self.params.motion_variances
        vx, vy, vt = (float(v) for v in self._motion_var)
        #: (var_xy, var_theta) when the motion covariance is diag(var_xy, var_xy, var_theta)
        self._isotropic_motion = (vx, vt) if vx == vy else None
        self._isotropic_cov = np.diag([vx, vx, vt]) if vx == vy else None
        self._isotropic_block = np.zeros((0, 3, 3))  # copies of it, one per particle
        self._r = self.params.measurement_noise
        self.reset(initial_pose)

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
        self._pose_cov: FloatArray | None = None
        self._score = np.zeros(n)
        self._ess = float(n)
        # Applied after the step's observations (at the final poses): with known
        # correspondence, per observation (z, rows matched or None for all, their slots,
        # rows with a new landmark, landmark id), in order; with unknown correspondence the
        # step's matches (z (J, 2), found (J, M), slots (J, M)).
        self._pending: list[tuple[FloatArray, IntArray | None, IntArray, IntArray, int]] = []
        self._matches: tuple[FloatArray, np.ndarray, IntArray] | None = None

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
        return normalise_log_weights(self._ps.log_weights)[1]

    @property
    def poses(self) -> FloatArray:
        return self._ps.poses

    @property
    def best_index(self) -> int:
        """Particle with the largest importance weight of the last update."""
        return int(np.argmax(self._score))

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
        known = self.params.known_correspondence
        odo, z, id_arr = validate_step_inputs(odometry, ranges, bearings, ids, known)
        p = self.params
        keep = z[:, 0] >= p.min_range
        if p.drop_edge_observations:  # clipped-arc fits at the edge of the scan (SLAMParams)
            keep &= (z[:, 0] <= p.max_range) & (np.abs(z[:, 1]) <= 0.5 * p.fov)
        if not keep.all():
            logger.debug("dropping %d observations (closer than min_range or at the scan "
                         "edge)", int((~keep).sum()))
            z = z[keep]
            id_arr = None if id_arr is None else id_arr[keep]
        self._predict(odo)
        self._pending = []
        if z.shape[0]:
            if known:
                for j in range(z.shape[0]):
                    self._observe_known(z[j], int(id_arr[j]))
            else:
                self._observe_all(z, self._candidates(z))
        self._finish()
        self._weigh_and_resample(had_observations=z.shape[0] > 0)

    # -- what the filters change ----------------------------------------------------------

    #: Refine the pose Gaussian by each matched measurement (Eq. 8-9).
    refines_pose: ClassVar[bool] = False
    #: Keep the refined pose covariance (FastSLAM 2.0 / CESLAM draw the pose from it).
    samples_refined_pose: ClassVar[bool] = False
    #: Associate and weigh with ``V + H_s Sigma_s H_s^T`` (FastSLAM 2.0 / CESLAM: the
    #: innovation covariance "that includes the motion noise") instead of Eq. 6's V.
    association_pose_term: ClassVar[bool] = False

    def _predict(self, odometry: FloatArray) -> None:
        """Eq. 3 for every particle (and the pose prior of Eq. 8-9 if the filter refines)."""
        raise NotImplementedError

    def _finish(self) -> None:
        """After the observation loop: apply the step's landmark updates (Eq. 11-13) and
        initialisations at the particles' final poses."""
        if self.params.known_correspondence:
            self._apply_pending_known()
        elif self._matches is not None:
            self._apply_matches(*self._matches)
            self._matches = None
        self._pose_cov = None

    # -- one observation ---------------------------------------------------------------------

    def _observe_all(self, z: FloatArray, cand: _Candidates) -> None:
        """Unknown correspondence: associate, weigh and (if the filter refines) fuse the
        step's J observations ``z`` (J, 2) together, and queue the landmark updates and
        initialisations.

        Eq. 4-7 of every candidate pair are computed once from the predicted poses; the
        innovations and Eq. 5 of all J observations against them in one broadcast. Each
        observation takes its maximum-likelihood landmark if that passes p0, in observation
        order and at most one observation per landmark (a landmark taken by an earlier
        observation of the step is not a candidate again). The refining filters then fuse
        all matched observations in one joint Kalman update (Eq. 8-9,
        :func:`.steps.refine_pose_joint`) and are weighted by their joint likelihood with
        the motion noise; FastSLAM 1.0 multiplies the Eq. 5 likelihoods of its matches.
        A new landmark contributes p0.
        """
        p = self.params
        ps = self._ps
        m, n_obs = ps.n, z.shape[0]
        log_p0 = p.log_p0
        poses = ps.poses
        pose_cov = self._pose_cov if self.association_pose_term else None
        iso = None
        if pose_cov is not None and self._isotropic_motion is not None:
            iso, pose_cov = self._isotropic_motion, None  # the prior is the motion noise
        c = cand.size
        if c == 0 or (cand.flat is not None and cand.flat.size == 0):
            found = np.zeros((n_obs, m), bool)
            cols = np.zeros((n_obs, m), np.int64)
            best = np.full((n_obs, m), -np.inf)
            terms = n0 = n1 = pos = None
        else:
            if cand.flat is None:  # every (particle, slot) pair as one (M, C) block
                terms = pair_terms(poses[:, 0:1], poses[:, 1:2], poses[:, 2:3], cand.lx,
                                   cand.ly, cand.s00, cand.s01, cand.s11, self._r,
                                   None if pose_cov is None else pose_cov[:, None], iso)
                n0, n1 = pair_innovations(poses[:, 2:3], terms, z)
                ll = pair_log_likelihood(n0, n1, terms)
                if not cand.ok.all():
                    ll[:, ~cand.ok] = -np.inf
            else:  # only the gated pairs (large maps, through the grid)
                rows = cand.rows
                lx, ly, s00, s01, s11 = cand.sub
                th = poses[:, 2].take(rows)
                terms = pair_terms(poses[:, 0].take(rows), poses[:, 1].take(rows), th, lx, ly,
                                   s00, s01, s11, self._r,
                                   None if pose_cov is None else pose_cov.take(rows, axis=0),
                                   iso)
                n0, n1 = pair_innovations(th, terms, z)
                sub = pair_log_likelihood(n0, n1, terms)
                sub[:, ~cand.ok.take(cand.flat)] = -np.inf
                ll = np.full((n_obs, m * c), -np.inf)
                ll[:, cand.flat] = sub
            ll = ll.reshape(n_obs, m, c)
            cols, best = _exclusive_argmax(ll, log_p0)
            found = best >= log_p0
            pos = np.arange(m) * c + cols  # flat (M, C) pair of each (observation, particle)
            if cand.flat is not None:
                pos = cand.pos[pos]
        if not self.refines_pose:
            inc = np.where(found, best, log_p0).sum(axis=0)
        elif found.any():
            inc = self._refine_all(z, found, pos, terms, n0, n1, best)
        else:
            inc = np.full(m, n_obs * log_p0)
        self._add_log_weights(inc)
        self._matches = (z, found, cand.slots[cols] if c else cols)

    def _refine_all(self, z: FloatArray, found: np.ndarray, pos: IntArray, terms: PairTerms,
                    n0: FloatArray, n1: FloatArray, best: FloatArray) -> FloatArray:
        """Eq. 8-9 of all matched observations, linearised at the predicted pose; returns the
        log-weight increments: the likelihood of the matches including the motion noise,
        plus log p0 per new landmark.

        A particle with one match gets the closed-form 2x2 update (its weight is the
        association's Eq. 5 with L); when some particle has several, all particles get the
        joint Kalman update of :func:`.steps.refine_pose_joint` and its joint likelihood
        (the same update, and for one match the same likelihood).
        """
        ps = self._ps
        m = ps.n
        n_obs = z.shape[0]
        log_p0 = self.params.log_p0
        n_found = found.sum(axis=0)
        n0 = n0.reshape(n_obs, -1)
        n1 = n1.reshape(n_obs, -1)
        if n_found.max() <= 1:
            rows = np.flatnonzero(n_found)
            obs = found.argmax(axis=0).take(rows)
            sel = pos[obs, rows]
            all_rows = rows.size == m
            dx, dy, q, r = (a.take(sel) for a in terms[:4])
            if self.association_pose_term:  # the association's L includes the pose term
                l00, l01, l11 = (a.take(sel) for a in (terms.l00, terms.l01,
                                                               terms.l11))
            else:  # ACSLAM: L = V + the pose term, for the matches only
                l00, l01, l11 = (a.take(sel) for a in (terms.v00, terms.v01, terms.v11))
                iso = self._isotropic_motion
                if iso is not None:  # see pair_terms
                    e00, e11 = isotropic_pose_term(q, *iso)
                    l00, l11 = l00 + e00, l11 + e11
                else:
                    e00, e01, e11 = pose_term(dx, dy, q, r, self._pose_cov if all_rows
                                              else self._pose_cov.take(rows, axis=0))
                    l00, l01, l11 = l00 + e00, l01 + e01, l11 + e11
            t = MeasurementTerms(dx, dy, q, r, n0[obs, sel], n1[obs, sel], l00, l01, l11, None)
            keep_cov = self.samples_refined_pose
            mean, cov = refine_pose_terms(ps.poses if all_rows else ps.poses.take(rows, axis=0),
                                          self._pose_cov if all_rows
                                          else self._pose_cov.take(rows, axis=0), t, keep_cov)
            if all_rows:
                ps.set_poses(mean)
            else:
                ps.set_pose_rows(rows, mean)
            if keep_cov:
                if all_rows:
                    self._pose_cov = cov
                else:
                    self._pose_cov[rows] = cov
            return np.where(found, best, log_p0).sum(axis=0)
        obs = np.arange(n_obs)[:, None]
        # (M, J) terms of each observation's match
        dx, dy, r, v00, v01, v11 = (a.take(pos).T for a in (terms.dx, terms.dy, terms.r,
                                                             terms.v00, terms.v01, terms.v11))
        inv_r = 1.0 / r
        inv_q = inv_r * inv_r
        h = np.empty((m, n_obs, 2, 3))  # Eq. 10 of each match
        h[:, :, 0, 0] = -dx * inv_r
        h[:, :, 0, 1] = -dy * inv_r
        h[:, :, 0, 2] = 0.0
        h[:, :, 1, 0] = dy * inv_q
        h[:, :, 1, 1] = -dx * inv_q
        h[:, :, 1, 2] = -1.0
        det = v00 * v11 - v01 * v01  # Eq. 6 of each match; its inverse is zero if unused
        scale = found.T / det
        w = np.empty((m, n_obs, 2, 2))
        w[:, :, 0, 0] = v11 * scale
        w[:, :, 1, 1] = v00 * scale
        w[:, :, 0, 1] = w[:, :, 1, 0] = -v01 * scale
        nu = np.empty((m, n_obs, 2))
        nu[:, :, 0] = n0[obs, pos].T
        nu[:, :, 1] = n1[obs, pos].T
        log_det_v = np.where(found.T, np.log(det), 0.0) if self.association_pose_term else None
        iso = self._isotropic_motion
        sqrt_cov = (np.sqrt([iso[0], iso[0], iso[1]]) if iso is not None
                    else motion_covariance_sqrt(ps.poses, self._motion_var))
        mean, cov, log_lik = refine_pose_joint(ps.poses, sqrt_cov, h, w, nu, log_det_v,
                                               with_cov=self.samples_refined_pose)
        ps.set_poses(mean)
        if cov is not None:
            self._pose_cov = cov
        if log_lik is None:
            return np.where(found, best, log_p0).sum(axis=0)
        return log_lik + (n_obs - n_found) * log_p0

    def _observe_known(self, z: FloatArray, landmark_id: int) -> None:
        """Known correspondence: the id selects the landmark in every particle, one
        observation at a time: weighed by Eq. 5 with the current pose covariance (if the
        filter has one: V + H_s Sigma_s H_s^T, for ACSLAM too) and, for the refining
        filters, Eq. 8-9 from the same terms; the refined covariance is the prior of the
        step's next observation."""
        ps = self._ps
        n = ps.n
        slot = ps.slot_of_id.get(landmark_id)
        if slot is None:
            self._add_log_weights(np.full(n, self.params.log_p0))
            self._pending.append((z, np.zeros(0, np.int64), np.zeros(0, np.int64),
                                  np.arange(n), landmark_id))
            return
        slots = np.full(n, slot)
        mu, sigma = ps.gather(np.arange(n), slots)
        poses = ps.poses
        t = measurement_terms(
            poses[:, 0], poses[:, 1], poses[:, 2], mu[:, 0], mu[:, 1], sigma[:, 0, 0],
            sigma[:, 0, 1], sigma[:, 1, 1], z, self._r, self._pose_cov,
        )
        self._add_log_weights(t.log_lik)
        if self.refines_pose:
            mean, self._pose_cov = refine_pose_terms(ps.poses, self._pose_cov, t)
            ps.set_poses(mean)
        self._pending.append((z, None, slots, np.zeros(0, np.int64), landmark_id))

    def _apply_matches(self, z: FloatArray, found: np.ndarray, slots: IntArray) -> None:
        """The step's landmark updates and initialisations, at the particles' final poses.

        The updates touch distinct (particle, slot) pairs (a landmark is matched at most once
        per step), so one vectorised call equals applying them one observation at a time;
        new landmarks are then added observation by observation, in order.
        """
        obs, rows = np.nonzero(found)
        if obs.size:
            self._update_landmarks(rows, slots[obs, rows], z[obs])
        if obs.size < found.size:
            for j in np.flatnonzero(~found.all(axis=1)).tolist():
                self._new_landmarks(np.flatnonzero(~found[j]), z[j])

    def _apply_pending_known(self) -> None:
        """Known correspondence: in order (an id may be seen twice in a step)."""
        ps = self._ps
        for z, rows, slots, rows_new, landmark_id in self._pending:
            if rows_new.size:
                slot = ps.slot_of_id.get(landmark_id)
                if slot is None:
                    self._new_known_landmark(z, landmark_id)
                    continue
                rows, slots = None, np.full(ps.n, slot)
            self._update_landmarks(rows, slots, z)

    def _population(self, ess: float) -> int | None:
        """Size of the next generation, or None for no resampling this step."""
        p = self.params
        m = self._ps.n
        if p.resample_ess_ratio >= 1.0 or ess < p.resample_ess_ratio * m:
            return m
        return None

    # -- shared pieces --------------------------------------------------------------------

    def _motion_prior(self, poses: FloatArray) -> FloatArray:
        """The pose prior of Eq. 8-9: the motion covariance (M, 3, 3) at ``poses``."""
        if self._isotropic_cov is not None:
            m = poses.shape[0]
            block = self._isotropic_block
            if block.shape[0] < m:
                block = self._isotropic_block = np.tile(self._isotropic_cov, (2 * m, 1, 1))
            return block[:m].copy()
        return motion_covariance(poses, self._motion_var)

    def _add_log_weights(self, increments: FloatArray) -> None:
        self._ps.add_log_weights(increments)
        self._score = self._score + increments

    def _candidates(self, z: FloatArray | None = None) -> _Candidates:
        """All landmarks (ungated filters) or those near the sensor footprint (gated).

        The gate covers the step's measurements ``z`` (J, 2) as well as the LRF's range and
        FOV: a landmark is observed at the range and bearing of its CENTRE, which for a post
        seen at the edge of the scan lies beyond ``max_range`` (by up to its radius) or
        beyond ``fov / 2`` (by up to ``asin(radius / range)``: about 7 degrees for the
        presets' posts at 1 m, 20 degrees close by). A fixed gate drops those landmarks
        from the association while they are being observed, so each such observation
        duplicated its landmark; the gate is therefore widened to the step's largest
        measured range and bearing plus the margins.
        """
        ps = self._ps
        counts = ps.counts
        if not self.gated:
            c = ps.max_count
            slots = np.arange(c)
            ok = slots[None, :] < counts[:, None]
            return _Candidates.from_arrays(slots, ps.means[:, :c], ps.covariances[:, :c], ok)
        p = self.params
        gate_range, gate_half_fov = p.gate_range, p.gate_half_fov
        if z is not None and z.shape[0]:
            gate_range = max(gate_range, float(z[:, 0].max()) + p.gate_range_margin)
            gate_half_fov = min(math.pi, max(
                gate_half_fov, float(np.abs(z[:, 1]).max()) + p.gate_bearing_margin))
        poses = ps.poses
        c = ps.max_count
        if c <= _GRID_MIN_SLOTS:
            # Small map: gate every slot. On a small block, evaluate Eq. 4-7 on the whole
            # (M, C) block with the pairs outside the gate masked to likelihood 0: one block
            # costs less than gathering the subset. On a large block (many particles) the
            # subset pays. Elementwise arithmetic gives the gated pairs the same values
            # either way.
            slots = np.arange(c)
            cand = _Candidates.from_arrays(slots, ps.means[:, :c], ps.covariances[:, :c],
                                           slots[None, :] < counts[:, None])
            cand.ok &= in_sensor_footprint_parts(
                poses[:, 0:1], poses[:, 1:2], poses[:, 2:3], cand.lx, cand.ly,
                gate_range, gate_half_fov,
            )
            if ps.n * c > _BLOCK_MAX_PAIRS:
                cand.restrict(cand.ok)
            return cand
        lo, hi = sector_bounds(
            poses, gate_range + _QUERY_SLACK, min(gate_half_fov + _QUERY_SLACK, math.pi)
        )
        slots = ps.grid_index().query(lo, hi)
        mu, sigma = ps.gather_columns(slots)
        cand = _Candidates.from_arrays(slots, mu, sigma, slots[None, :] < counts[:, None])
        # The gate: Eq. 4 from the step's predicted poses inside range and FOV (+ margins).
        cand.restrict(cand.ok & in_sensor_footprint_parts(
            poses[:, 0:1], poses[:, 1:2], poses[:, 2:3], cand.lx, cand.ly,
            gate_range, gate_half_fov,
        ))
        return cand

    def _terms_at(self, rows: IntArray | None, mu: FloatArray, sigma: FloatArray,
                  z: FloatArray) -> MeasurementTerms:
        """Eq. 4, 6, 7 of landmark (mu, sigma) per row (None: all), seen as z from the rows'
        current poses, for the landmark update."""
        poses = self._ps.poses if rows is None else self._ps.poses.take(rows, axis=0)
        z = np.asarray(z)
        return measurement_terms(
            poses[:, 0], poses[:, 1], poses[:, 2], mu[:, 0], mu[:, 1],
            sigma[:, 0, 0], sigma[:, 0, 1], sigma[:, 1, 1], z.T, self._r, with_log_lik=False,
        )

    def _update_landmarks(
        self, rows: IntArray | None, slots: IntArray, z: FloatArray,
        mu: FloatArray | None = None, sigma: FloatArray | None = None,
        terms: MeasurementTerms | None = None,
    ) -> None:
        """Eq. 11-13 for landmark (row, slot) pairs seen as z ((2,) or (N, 2)) from the rows'
        current poses. ``rows=None`` means every particle. ``mu``/``sigma`` and the
        measurement ``terms`` (without pose covariance) may be passed when already known."""
        ps = self._ps
        if rows is not None and rows.size == 0:
            return
        if mu is None or sigma is None:
            mu, sigma = ps.gather(np.arange(ps.n) if rows is None else rows, slots)
        if terms is None:
            terms = self._terms_at(rows, mu, sigma, z)
        new_mu, new_sigma = ekf_update_terms(mu, sigma, terms, self._r)
        ps.write_landmarks(np.arange(ps.n) if rows is None else rows, slots, new_mu, new_sigma)

    def _new_landmarks(self, rows: IntArray, z: FloatArray) -> IntArray:
        """Initialise landmarks for ``rows`` from z (inverse of g); returns their slots."""
        mean, cov = init_landmark(self._ps.poses.take(rows, axis=0), z, self._r)
        return self._ps.append_landmarks(rows, mean, cov)

    def _new_known_landmark(self, z: FloatArray, landmark_id: int) -> None:
        ps = self._ps
        mean, cov = init_landmark(ps.poses, z, self._r)
        ps.append_known(landmark_id, mean, cov)

    def _weigh_and_resample(self, had_observations: bool) -> None:
        ps = self._ps
        log_w, w = normalise_log_weights(ps.log_weights)
        self._ess = float(min(max(1.0 / float(np.dot(w, w)), 1.0), w.shape[0]))
        if not had_observations:
            return
        n_next = self._population(self._ess)
        if n_next is None:
            ps.set_log_weights(log_w)
            return
        idx = low_variance_resample(w, n_next, self._rng)
        ps.resample(idx)
        self._score = log_w[idx]


class FastSLAM1(SLAMFilter):
    """FastSLAM 1.0: odometry proposal (Eq. 3), ML association over all landmarks, landmark
    EKF (Eq. 11-13), weight = Eq. 5 of the associated measurement."""

    name = "fastslam1"

    def _predict(self, odometry: FloatArray) -> None:
        ps = self._ps
        ps.set_poses(sample_motion(ps.poses, odometry, self._motion_var, self._rng))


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

    def _predict(self, odometry: FloatArray) -> None:
        ps = self._ps
        mean = compose(ps.poses, odometry)
        ps.set_poses(mean)
        self._pose_cov = self._motion_prior(mean)

    def _finish(self) -> None:
        ps = self._ps
        ps.set_poses(sample_gaussian(ps.poses, self._pose_cov, self._rng))
        super()._finish()


class CESLAM(FastSLAM2):
    """CESLAM: FastSLAM 2.0 that evaluates only landmarks whose predicted measurement lies
    inside the LRF's range and FOV, gathered through a spatial index, so its cost depends
    on the landmarks in range and not on the map size."""

    name = "ceslam"
    gated = True


class ACSLAM(CESLAM):
    """ACSLAM: CESLAM whose particles are predicted by odometry only (Eq. 3), refined to the
    Eq. 8-9 mean (no second draw) and landmark-updated (Eq. 11-13) only through the
    maximum-likelihood landmark, with the next population P from the ESS (Eq. 14-16)."""

    name = "acslam"
    samples_refined_pose = False
    association_pose_term = False

    def _initial_population(self) -> int:
        p = self.params
        return int(min(max(p.n_particles, p.m_min), p.m_max))

    def _row_capacity(self) -> int:
        return max(self._initial_population(), self.params.m_max)

    def _predict(self, odometry: FloatArray) -> None:
        ps = self._ps
        ps.set_poses(sample_motion(ps.poses, odometry, self._motion_var, self._rng))
        self._pose_cov = self._motion_prior(ps.poses)

    def _finish(self) -> None:
        SLAMFilter._finish(self)  # the refined means are the poses: no draw

    def _population(self, ess: float) -> int:
        p = self.params
        return population_size(ess, self._ps.n, p.m_min, p.m_max)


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
