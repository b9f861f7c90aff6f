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
   FastSLAM 1.0 / ACSLAM sample Eq. 3.
2. For each observation, in order (each vectorised over particles): data association,
   weight, and the filter's pose/landmark update (below).
3. FastSLAM 2.0 / CESLAM draw each particle's pose from its refined Gaussian (Eq. 8-9) and
   then apply the landmark updates (Eq. 11-13) and initialisations at the drawn pose.
4. On a step with observations: ESS (Eq. 14-15) and low-variance resampling, to M particles
   (fixed filters; every such step by default, see ``SLAMParams.resample_ess_ratio``) or
   to the Eq. 16 population P (ACSLAM, every step with observations). A step without
   observations leaves the weights alone, so there is nothing to resample.

**Data association** (unknown correspondence): for each particle, the log of Eq. 5 is
computed for its candidate landmarks (all of them, or for CESLAM / ACSLAM only those whose
predicted measurement lies within ``max_range`` and the FOV, plus the gate margins; the
others get likelihood 0 and no arithmetic beyond the prediction Eq. 4 that decides the
gate). If the largest likelihood is below ``p0`` a new landmark is initialised from the
measurement, otherwise the maximum-likelihood landmark is the one observed (PAPER-NOTES).
A landmark produces at most one observation per step: a landmark already matched or created
by an earlier observation of the same step is not a candidate again. With known
correspondence the observation's id selects the slot directly.

The likelihood used for association and weight is Eq. 5 with the innovation covariance of
Eq. 6 for FastSLAM 1.0 (the pose is a sample), and Eq. 6 plus the pose term
``H_s Sigma_s H_s^T`` for the others (the weight "that includes the motion noise"). A new
landmark contributes ``p0`` to the weight.

**Reading of ACSLAM** (Section 3): "particles are predicted only by odometry readings, and
are updated only when an expected measurement has a maximum likelihood". Each particle is
drawn from the odometry motion model (Eq. 3), with the motion covariance as its pose prior;
each observation whose maximum-likelihood landmark passes p0 refines the pose to the MEAN
of Eq. 8-9 (no second draw: the only randomness is the odometry) and updates that landmark
(Eq. 11-13) at the refined pose; the population of the next generation is P of Eq. 16.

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
    association_log_likelihood,
    association_log_likelihood_parts,
    compose,
    ekf_update,
    in_sensor_footprint_parts,
    init_landmark,
    innovation_covariance,
    linearise,
    low_variance_resample,
    motion_covariance,
    normalise_log_weights,
    population_size,
    refine_pose,
    sample_gaussian,
    sample_motion,
)

logger = logging.getLogger(__name__)

#: Extra radius (m) and angle (rad) of the grid query over the gate, so the candidates stay
#: a superset while the pose is refined during a step.
_QUERY_SLACK = 0.1


@dataclass
class _Candidates:
    """The landmarks that may be associated this step, as contiguous (M, C) components.

    ``ok`` marks the (particle, candidate) pairs still available: the slot exists in that
    particle and has not been matched earlier in this step.
    """

    slots: IntArray  # (C,)
    lx: FloatArray
    ly: FloatArray
    s00: FloatArray
    s01: FloatArray
    s11: FloatArray
    ok: np.ndarray

    @classmethod
    def from_arrays(cls, slots: IntArray, mu: FloatArray, sigma: FloatArray,
                    ok: np.ndarray) -> _Candidates:
        c = np.ascontiguousarray
        return cls(slots, c(mu[..., 0]), c(mu[..., 1]), c(sigma[..., 0, 0]),
                   c(sigma[..., 0, 1]), c(sigma[..., 1, 1]), ok)

    @property
    def size(self) -> int:
        return int(self.slots.shape[0])


@dataclass
class _Match:
    """Outcome of associating one measurement, per particle."""

    found: np.ndarray  # (M,) bool: an existing landmark passed p0
    slots: IntArray  # (M,) slot of the matched landmark (meaningless where not found)
    log_lik: FloatArray  # (M,) log Eq. 5 of the match
    mu: FloatArray  # (M, 2) matched landmark mean
    sigma: FloatArray  # (M, 2, 2) matched landmark covariance

    @property
    def all_found(self) -> bool:
        return bool(self.found.all())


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
        keep = z[:, 0] >= self.params.min_range
        if not keep.all():
            logger.debug("dropping %d observations closer than min_range", int((~keep).sum()))
            z = z[keep]
            id_arr = None if id_arr is None else id_arr[keep]
        self._predict(odo)
        if z.shape[0]:
            candidates = None if known else self._candidates()
            for j in range(z.shape[0]):
                if known:
                    self._observe_known(z[j], int(id_arr[j]))
                else:
                    self._observe(z[j], self._associate(z[j], candidates))
        self._finish()
        self._weigh_and_resample(had_observations=z.shape[0] > 0)

    # -- hooks the filters override ---------------------------------------------------------

    def _predict(self, odometry: FloatArray) -> None:
        raise NotImplementedError

    def _observe(self, z: FloatArray, match: _Match) -> None:
        raise NotImplementedError

    def _observe_known(self, z: FloatArray, landmark_id: int) -> None:
        raise NotImplementedError

    def _finish(self) -> None:
        """End of the observation loop (FastSLAM 2.0 draws its poses here)."""

    def _population(self, ess: float) -> int | None:
        """Size of the next generation, or None for no resampling this step."""
        p = self.params
        m = self._ps.n
        if p.resample_ess_ratio >= 1.0 or ess < p.resample_ess_ratio * m:
            return m
        return None

    # -- shared pieces --------------------------------------------------------------------

    def _add_log_weights(self, increments: FloatArray) -> None:
        self._ps.add_log_weights(increments)
        self._score = self._score + increments

    def _candidates(self) -> _Candidates:
        """All landmarks (ungated filters) or those near the sensor footprint (gated)."""
        ps = self._ps
        counts = ps.counts
        if not self.gated:
            c = ps.max_count
            slots = np.arange(c)
            ok = slots[None, :] < counts[:, None]
            return _Candidates.from_arrays(slots, ps.means[:, :c], ps.covariances[:, :c], ok)
        p = self.params
        lo, hi = sector_bounds(
            ps.poses, p.gate_range + _QUERY_SLACK, min(p.gate_half_fov + _QUERY_SLACK, math.pi)
        )
        slots = ps.grid.query(lo, hi)
        mu, sigma = ps.gather_columns(slots)
        return _Candidates.from_arrays(slots, mu, sigma, slots[None, :] < counts[:, None])

    def _associate(self, z: FloatArray, cand: _Candidates) -> _Match:
        """Maximum-likelihood data association with the new-landmark threshold p0.

        The matched candidates are marked used in ``cand`` (one observation per landmark
        and step).
        """
        ps = self._ps
        m = ps.n
        if cand.size == 0:
            return _Match(np.zeros(m, bool), np.zeros(m, np.int64), np.full(m, -np.inf),
                          np.zeros((m, 2)), np.zeros((m, 2, 2)))
        if self.gated:
            ll = self._gated_log_likelihood(z, cand)
        else:
            poses = ps.poses
            pose_cov = None if self._pose_cov is None else self._pose_cov[:, None]
            ll = association_log_likelihood_parts(
                poses[:, 0:1], poses[:, 1:2], poses[:, 2:3], cand.lx, cand.ly,
                cand.s00, cand.s01, cand.s11, z, self._r, pose_cov,
            )
            ll = np.where(cand.ok, ll, -np.inf)
        rows = np.arange(m)
        col = np.argmax(ll, axis=1)
        best = ll[rows, col]
        found = best >= self.params.log_p0
        cand.ok[rows[found], col[found]] = False
        slots = cand.slots[col]
        mu, sigma = ps.gather(rows, slots)
        return _Match(found, slots, best, mu, sigma)

    def _gated_log_likelihood(self, z: FloatArray, cand: _Candidates) -> FloatArray:
        """Eq. 5 only for candidates whose Eq. 4 prediction is inside range and FOV; the
        others keep likelihood 0 (log -inf) and get no further arithmetic."""
        p = self.params
        poses = self._ps.poses
        gate = cand.ok & in_sensor_footprint_parts(
            poses[:, 0:1], poses[:, 1:2], poses[:, 2:3], cand.lx, cand.ly,
            p.gate_range, p.gate_half_fov,
        )
        flat = np.flatnonzero(gate)
        ll = np.full(gate.shape, -np.inf)
        if flat.size:
            rows = flat // cand.size
            sub = poses.take(rows, axis=0)
            pose_cov = None if self._pose_cov is None else self._pose_cov.take(rows, axis=0)
            ll.ravel()[flat] = association_log_likelihood_parts(
                sub[:, 0], sub[:, 1], sub[:, 2],
                cand.lx.ravel().take(flat), cand.ly.ravel().take(flat),
                cand.s00.ravel().take(flat), cand.s01.ravel().take(flat),
                cand.s11.ravel().take(flat), z, self._r, pose_cov,
            )
        return ll

    def _measure(self, poses: FloatArray, mu: FloatArray, sigma: FloatArray, z: FloatArray):
        """Innovation, Jacobians (Eq. 7, 10) and V (Eq. 6) of one landmark per row."""
        nu, h_lm, h_s = linearise(poses, mu, z)
        return nu, h_lm, h_s, innovation_covariance(h_lm, sigma, self._r)

    def _update_landmarks(
        self, rows: IntArray | None, slots: IntArray, z: FloatArray,
        mu: FloatArray | None = None, sigma: FloatArray | None = None,
    ) -> None:
        """Eq. 11-13 for landmark (row, slot) pairs seen as z ((2,) or (N, 2)) from the
        rows' current poses. ``rows=None`` means every particle; ``mu``/``sigma`` may pass
        the landmarks when the caller already has them."""
        ps = self._ps
        if rows is None:
            rows, poses = np.arange(ps.n), ps.poses
        elif rows.size == 0:
            return
        else:
            poses = ps.poses.take(rows, axis=0)
        if mu is None or sigma is None:
            mu, sigma = ps.gather(rows, slots)
        nu, h_lm, _, v = self._measure(poses, mu, sigma, z)
        new_mu, new_sigma = ekf_update(mu, sigma, h_lm, v, self._r, nu)
        ps.write_landmarks(rows, slots, new_mu, new_sigma)

    def _new_landmarks(self, rows: IntArray, z: FloatArray) -> IntArray:
        """Initialise landmarks for ``rows`` from z (inverse of g); returns their slots."""
        mean, cov = init_landmark(self._ps.poses.take(rows, axis=0), z, self._r)
        return self._ps.append_landmarks(rows, mean, cov)

    def _new_known_landmark(self, z: FloatArray, landmark_id: int) -> None:
        ps = self._ps
        mean, cov = init_landmark(ps.poses, z, self._r)
        ps.append_known(landmark_id, mean, cov)

    def _known_match(self, z: FloatArray, landmark_id: int) -> _Match | None:
        """Known correspondence: the landmark with this id in every particle (None if new)."""
        ps = self._ps
        slot = ps.slot_of_id.get(landmark_id)
        if slot is None:
            return None
        rows = np.arange(ps.n)
        slots = np.full(ps.n, slot)
        mu, sigma = ps.gather(rows, slots)
        log_lik = association_log_likelihood(ps.poses, mu, sigma, z, self._r, self._pose_cov)
        return _Match(np.ones(ps.n, bool), slots, log_lik, mu, sigma)

    def _weigh(self, match: _Match) -> None:
        """Multiply in Eq. 5 of the match, or p0 for a new landmark."""
        inc = match.log_lik if match.all_found else np.where(
            match.found, match.log_lik, self.params.log_p0)
        self._add_log_weights(inc)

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

    def _observe(self, z: FloatArray, match: _Match) -> None:
        self._weigh(match)
        if match.all_found:
            self._update_landmarks(None, match.slots, z, match.mu, match.sigma)
            return
        rows_old = np.flatnonzero(match.found)
        self._update_landmarks(rows_old, match.slots[rows_old], z,
                               match.mu[rows_old], match.sigma[rows_old])
        self._new_landmarks(np.flatnonzero(~match.found), z)

    def _observe_known(self, z: FloatArray, landmark_id: int) -> None:
        match = self._known_match(z, landmark_id)
        if match is None:
            self._add_log_weights(np.full(self._ps.n, self.params.log_p0))
            self._new_known_landmark(z, landmark_id)
            return
        self._observe(z, match)


class FastSLAM2(SLAMFilter):
    """FastSLAM 2.0: the proposal uses the measurements. Each particle's pose Gaussian
    (odometry prediction, motion covariance) is refined by every associated measurement
    (Eq. 8-9, sequentially), then SAMPLED; landmarks are updated (Eq. 11-13) or initialised
    at the sampled pose. The weight is Eq. 5 with the innovation covariance including the
    motion noise."""

    name = "fastslam2"

    def _predict(self, odometry: FloatArray) -> None:
        ps = self._ps
        mean = compose(ps.poses, odometry)
        ps.set_poses(mean)
        self._pose_cov = motion_covariance(mean, self._motion_var)
        # (z, rows matched, their slots, rows with a new landmark, landmark id or None)
        self._pending: list[tuple[FloatArray, IntArray | None, IntArray, IntArray,
                                  int | None]] = []

    def _refine(self, rows: IntArray | None, mu: FloatArray, sigma: FloatArray,
                z: FloatArray) -> None:
        """Eq. 8-9 for ``rows`` (None: all): replace their pose Gaussian by the refined one."""
        ps = self._ps
        if rows is None:
            poses, pose_cov = ps.poses, self._pose_cov
        elif rows.size == 0:
            return
        else:
            poses, pose_cov = ps.poses.take(rows, axis=0), self._pose_cov.take(rows, axis=0)
        nu, _, h_s, v = self._measure(poses, mu, sigma, z)
        mean, cov = refine_pose(poses, pose_cov, h_s, v, nu)
        if rows is None:
            ps.set_poses(mean)
            self._pose_cov = cov
        else:
            ps.set_pose_rows(rows, mean)
            self._pose_cov[rows] = cov

    def _split(self, match: _Match):
        """(rows matched or None for all, their slots, mu, sigma, rows needing a new one)."""
        if match.all_found:
            return None, match.slots, match.mu, match.sigma, np.zeros(0, np.int64)
        rows = np.flatnonzero(match.found)
        return (rows, match.slots[rows], match.mu[rows], match.sigma[rows],
                np.flatnonzero(~match.found))

    def _observe(self, z: FloatArray, match: _Match) -> None:
        self._weigh(match)
        rows, slots, mu, sigma, rows_new = self._split(match)
        self._refine(rows, mu, sigma, z)
        self._pending.append((z, rows, slots, rows_new, None))

    def _observe_known(self, z: FloatArray, landmark_id: int) -> None:
        match = self._known_match(z, landmark_id)
        if match is None:
            n = self._ps.n
            self._add_log_weights(np.full(n, self.params.log_p0))
            self._pending.append((z, np.zeros(0, np.int64), np.zeros(0, np.int64),
                                  np.arange(n), landmark_id))
            return
        self._weigh(match)
        self._refine(None, match.mu, match.sigma, z)
        self._pending.append((z, None, match.slots, np.zeros(0, np.int64), landmark_id))

    def _draw_poses(self) -> None:
        ps = self._ps
        ps.set_poses(sample_gaussian(ps.poses, self._pose_cov, self._rng))

    def _finish(self) -> None:
        self._draw_poses()
        if self.params.known_correspondence:
            self._apply_pending_known()
        else:
            self._apply_pending()
        self._pose_cov = None

    def _apply_pending(self) -> None:
        """Landmark updates and initialisations of the step, at the drawn poses.

        The updates touch distinct (particle, slot) pairs (a landmark is matched at most once
        per step), so applying them in one vectorised call equals applying them in order.
        """
        pending = self._pending
        if not pending:
            return
        n = self._ps.n
        every = np.arange(n)
        rows = [every if p[1] is None else p[1] for p in pending]
        counts = [r.size for r in rows]
        if sum(counts):
            z = np.repeat(np.stack([p[0] for p in pending]), counts, axis=0)
            self._update_landmarks(np.concatenate(rows),
                                   np.concatenate([p[2] for p in pending]), z)
        for z_j, _, _, rows_new, _ in pending:
            if rows_new.size:
                self._new_landmarks(rows_new, z_j)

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


class CESLAM(FastSLAM2):
    """CESLAM: FastSLAM 2.0 that evaluates only landmarks whose predicted measurement lies
    inside the LRF's range and FOV, gathered through a spatial index, so its cost depends
    on the landmarks in range and not on the map size."""

    name = "ceslam"
    gated = True


class ACSLAM(CESLAM):
    """ACSLAM: CESLAM whose particles are predicted by odometry only (Eq. 3), refined to the
    Eq. 8-9 mean and landmark-updated (Eq. 11-13) only through the maximum-likelihood
    landmark, with the next population P from the ESS (Eq. 14-16)."""

    name = "acslam"

    def _initial_population(self) -> int:
        p = self.params
        return int(min(max(p.n_particles, p.m_min), p.m_max))

    def _row_capacity(self) -> int:
        return max(self._initial_population(), self.params.m_max)

    def _predict(self, odometry: FloatArray) -> None:
        ps = self._ps
        ps.set_poses(sample_motion(ps.poses, odometry, self._motion_var, self._rng))
        self._pose_cov = motion_covariance(ps.poses, self._motion_var)

    def _observe(self, z: FloatArray, match: _Match) -> None:
        self._weigh(match)
        rows, slots, mu, sigma, rows_new = self._split(match)
        self._refine(rows, mu, sigma, z)
        self._update_landmarks(rows, slots, z, mu, sigma)
        if rows_new.size:
            self._new_landmarks(rows_new, z)

    def _observe_known(self, z: FloatArray, landmark_id: int) -> None:
        match = self._known_match(z, landmark_id)
        if match is None:
            self._add_log_weights(np.full(self._ps.n, self.params.log_p0))
            self._new_known_landmark(z, landmark_id)
            return
        self._observe(z, match)

    def _finish(self) -> None:
        self._pose_cov = None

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
