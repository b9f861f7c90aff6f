"""Parameters shared by the four filters of the FastSLAM family (FastSLAM 1.0 / 2.0, CESLAM,
ACSLAM).

Units are SI (m, rad). The paper's simulations use 1 px = 1 cm
(docs/paper-reading.md#units-and-scale), so its "variance of 0.1 pixel" is
0.1 px^2 = 1e-5 m^2 on each odometry increment component.

What the paper does not give, and what is chosen here (each documented on its field):

* the rotational odometry noise (``var_dtheta``),
* the filter's assumed measurement noise R. Landmark observations come from a circle fit to
  a cluster of laser hits (``acslam_gym.landmarks``), which is noisier than a single beam, so
  the filter assumes ``var_range = 1e-4 m^2`` (1 cm standard deviation) and
  ``var_bearing = (1 deg)^2`` rather than the raw-beam 1e-5 m^2,
* the data association rule (:mod:`.kernels`, ``associate_eq5``): a chi-square gate on the
  Mahalanobis distance of each (observation, landmark) pair (``gate_probability``), one
  observation per landmark and step solved jointly per particle, and a separate
  new-landmark threshold ``new_landmark_d2``; the weight ``p0`` of an observation that
  matches no landmark.

R must be strictly positive even when the simulated sensor is noise-free: Eq. 5 and Eq. 11
divide by it. The motion noise may be exactly zero (the paper's Case II); the filters then
never divide by the motion covariance (Eq. 8-9 are evaluated in their Kalman form).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

#: The Mahalanobis distance^2 (at V = R) that the default weight p0 of an unmatched
#: observation maps to, and the default new-landmark threshold ``new_landmark_d2``.
#: Not the 3-sigma chi-square gate (13.8 at 99.9 %): after resampling, a particle cloud of
#: 10-20 particles is overconfident (it forgets its map uncertainty, Bailey et al. 2006), so
#: on returning to a mapped area a tight gate rejects the old landmarks and duplicates them.
#: d^2 = 50 (about 7 sigma: 7 cm in range, 7 degrees in bearing with the default R) closes
#: those loops on the synthetic benchmark, and stays far below the spacing of the paper's
#: landmark posts. Lower it for densely packed landmarks.
DEFAULT_GATE_D2 = 50.0


#: The default chi-square gate probability (2 dof): d^2 <= 50.7 (7.1 sigma). Not 0.999
#: (13.8): the innovation covariance of FastSLAM 1.0 / ACSLAM (Eq. 6's V) has no pose
#: term, and 10-20 particles under-represent the pose uncertainty after a loop, so a 99.9 %
#: gate rejects true re-observations on returning to a mapped area (measured on Case I,
#: 30 runs: 1.6-1.9x the true landmark count without existence management against
#: 1.4-1.5x at d^2 = 36.8; docs/results.md).
DEFAULT_GATE_PROBABILITY = 1.0 - 1e-11
#: The default new-landmark threshold on d^2 (10 sigma): between the gate and this, an
#: unmatched observation is rejected as an outlier.
DEFAULT_NEW_LANDMARK_D2 = 100.0


def p0_from_mahalanobis(d2: float, var_range: float, var_bearing: float) -> float:
    """The Eq. 5 likelihood of an innovation at Mahalanobis distance^2 ``d2`` when V = R.

    A threshold ``p0`` on the likelihood is the same as a Mahalanobis gate ``d2`` on a
    landmark whose innovation covariance equals the measurement noise R (a well-known
    landmark seen from a well-known pose). For less certain landmarks V is larger, the peak
    likelihood lower, and the same p0 admits a slightly smaller d^2; this is the paper's
    rule (a threshold on Eq. 5) and is what the filters apply.
    """
    det_r = var_range * var_bearing
    return float(math.exp(-0.5 * d2) / (2.0 * math.pi * math.sqrt(det_r)))


def chi2_2dof_quantile(probability: float) -> float:
    """The chi-square quantile with 2 degrees of freedom: ``-2 ln(1 - probability)`` (the
    2-dof chi-square CDF is ``1 - exp(-d2 / 2)``); 0.99 -> 9.21, 0.999 -> 13.82."""
    return -2.0 * math.log1p(-probability)


_DEFAULT_VAR_RANGE = 1e-4
_DEFAULT_VAR_BEARING = math.radians(1.0) ** 2


@dataclass(frozen=True)
class SLAMParams:
    """Every knob of the FastSLAM-family filters.

    Attributes:
        n_particles: particles of the fixed-size filters (FastSLAM 1.0 / 2.0, CESLAM). Table 1
            gives them 16, the average population ACSLAM used. ACSLAM starts with
            ``clip(n_particles, m_min, m_max)`` particles.
        m_min: ACSLAM's smallest population (paper: 10).
        m_max: ACSLAM's largest population (paper: 20).
        var_dx: variance (m^2) of the forward odometry increment noise, per step
            (paper: 0.1 px^2 = 1e-5 m^2).
        var_dy: variance (m^2) of the lateral odometry increment noise, per step (same).
        var_dtheta: variance (rad^2) of the rotational increment noise, per step. Not in the
            paper; 1.2e-5 rad^2 (about 0.2 deg standard deviation) is our documented choice.
        var_dx_per_m: variance (m^2) added to ``var_dx`` per metre the step's increment
            drives (``|(dx, dy)|``): an odometry motion model whose noise grows with the
            motion (variances add along the path, so it does not depend on the step length;
            kernels.motion_variances_eq3). Default 0.
        var_dy_per_m: the same for ``var_dy`` (m^2 per m).
        var_dtheta_per_m: the same for ``var_dtheta`` (rad^2 per m).
        var_dtheta_per_rad: variance (rad^2) added to ``var_dtheta`` per radian the step
            turns (``|dtheta|``).
        turn_rate_noise_sd: sd (rad/s) of a turn-rate error of the odometry that is
            correlated in time, a first-order Gauss-Markov process (while the robot moves,
            its odometry turns by this error times the time): the model the batch smoother
            (:mod:`acslam_gym.slam.smoother`) estimates with the path, one value per pose
            node. 0 (the default) leaves it out. With it the smoother's heading noise is
            ``var_dtheta`` per step plus the process, without the per-metre and per-radian
            terms, which stand in for the correlation in a white model. The filters do not
            use it. :func:`acslam_gym.slam.noise.turn_rate_noise_fit` measures it.
        turn_rate_noise_time_constant_s: the process's time constant (s); > 0 when
            ``turn_rate_noise_sd`` is.
        var_range: the filter's assumed range noise (m^2) in R (circle-fit centres: 1e-4).
        var_bearing: the filter's assumed bearing noise (rad^2) in R (``(1 deg)^2``).
        p0: the Eq. 5 likelihood (a density, 1/(m rad)) an observation that matches no
            landmark contributes to the weight (a new landmark or a rejected outlier), and the
            floor of a match: a pair whose likelihood is below p0 is never matched
            (docs/paper-reading.md#data-association-threshold). The default is the
            likelihood at d^2 = 50 when V = R (:func:`p0_from_mahalanobis`, see
            :data:`DEFAULT_GATE_D2`).
        gate_probability: the chi-square association gate (2 dof): an observation may be
            matched to a landmark only when the Mahalanobis distance^2 of its innovation
            (under the covariance that weighs it, Eq. 6's V or V + H_s Sigma_s H_s^T) is at
            most ``chi2_2dof_quantile(gate_probability)`` (default ``1 - 1e-11`` -> 50.7; see
            :data:`DEFAULT_GATE_PROBABILITY`; 0.999 -> 13.8). The matches of a
            step are the one-to-one assignment of the gated pairs with the largest joint
            likelihood (kernels.associate_eq5).
        new_landmark_d2: an observation left unmatched makes a new landmark only when its
            Mahalanobis distance^2 to EVERY landmark evaluated exceeds this; otherwise it is
            rejected (an outlier, or the loser of two observations of one landmark) and
            changes no landmark. Must be at least the gate's d^2. Default 100.
        landmark_existence: manage the landmarks' existence (unknown correspondence only; with
            known correspondence the ids say which landmarks exist). Each landmark copy has
            an existence log odds ``l``: 0 when it is made (provisional), ``+existence_hit``
            (at most ``existence_max``) each step it is matched, ``-existence_miss`` each step
            with observations in which it is predicted inside the sensor's view
            (:attr:`view_range`, :attr:`view_half_fov`, from the particle's final pose) and
            no observation lies within ``new_landmark_d2`` of it; it is removed when ``l <
            existence_remove``. A step without observations is no evidence (a log such as
            MRCLAM's records measurements only when the camera saw something). In the
            binary Bayes filter of a detector with detection probability ``p_D`` and
            false-alarm probability ``p_F``: hit = ln(p_D / p_F), miss = -ln((1 - p_D) /
            (1 - p_F)).
        existence_hit: log-odds rise per re-observation (default 2.0: ``p_D / p_F = 7.4``).
        existence_miss: log-odds fall per unexplained in-view miss (default 1.0).
        existence_remove: removal threshold (default -1.5: a provisional landmark missed twice
            before it is seen again is removed).
        existence_max: the log odds saturate here (default 8.0), so a landmark that has
            left the world is removed after about ``(existence_max - existence_remove) /
            existence_miss`` misses.
        existence_decay: the fall per step with observations of a provisional landmark's
            log odds (at most 0: never re-observed more often than missed), in view or
            not, among the particle's newest ``kernels.DECAY_WINDOW`` (128) landmarks; so
            a landmark made from a spurious observation and never seen again is removed
            after ``-existence_remove / existence_decay`` steps with observations
            (default 0.005: 300 such steps, 30 s on Case I, about 1.5 laps of its tour:
            shorter lifetimes removed real landmarks seen once per lap before the loop
            closed, which broke the loop closure). 0 keeps provisional landmarks until
            they are missed in view.
        max_range: LRF range (m); paper preset 110 px = 1.10 m.
        fov: LRF field of view (rad), centred on the heading; paper: pi (-pi/2 .. pi/2).
        gate_range_margin: CESLAM / ACSLAM evaluate a landmark only when its predicted range is
            at most ``max_range + gate_range_margin`` (m) ...
        gate_bearing_margin: ... and its predicted bearing within ``fov / 2 +
            gate_bearing_margin`` (rad). The margins keep a landmark seen at the edge of the
            LRF from being gated out by a small pose error (which would duplicate it). Set
            both to 0 for the strict paper gate.
        min_range: observations closer than this (m) are inside the robot body and are
            dropped (their bearing is meaningless); predicted ranges are clamped to
            :data:`acslam_gym.slam.kernels.MIN_RANGE` in the Jacobians so a particle sitting on
            a landmark never gives NaN.
        drop_edge_observations: drop observations whose measured centre lies beyond
            ``max_range`` or outside ``fov / 2``. Such a landmark is seen only in part (its
            arc is clipped by the LRF's range or FOV) and the circle fit of its centre is
            biased and noisy: measured on ``case1`` with paper noise (3 runs, 6906
            observations), range sd 21-31 mm and bearing sd up to 2.1 deg with 99th
            percentiles of 83-100 mm / 8 deg, against 5-9 mm and 0.1-0.6 deg inside the
            scan. Such outliers sit at d^2 >> 50 from their landmark, so they made new
            (duplicate) landmarks or dragged the matched one. Default True; it changes
            nothing for a point-landmark sensor without that effect.
        acslam_association_pose_term: ACSLAM associates and weighs its observations (unknown
            correspondence) with ``V + H_s Sigma_s H_s^T`` instead of Eq. 6's V alone:
            ``Sigma_s`` is the motion covariance of the step (the prior its Eq. 8-9
            refinement already uses, :func:`.kernels.motion_covariance_eq3`), so the
            association, the weight and the refinement read one model of the pose, as in
            FastSLAM 2.0 / CESLAM and in ACSLAM's own known-correspondence weight. Default
            False: Eq. 5-6 as the paper prints them (Case I). The MRCLAM preset turns it on
            (:meth:`mrclam`). FastSLAM 1.0 has no pose prior (it does not refine) and
            FastSLAM 2.0 / CESLAM always have the term, so the field changes ACSLAM only.
        known_correspondence: use landmark ids given with the observations instead of
            maximum-likelihood data association.
        gate_known_correspondence: with known correspondence, the chi-square gate of
            ``gate_probability`` still rejects an observation of a mapped id whose
            innovation lies beyond it (an outlier, such as a camera range off by metres):
            it is weighed with p0 and changes no pose or landmark (default True).
        resample_ess_ratio: the fixed-size filters resample on a step with observations when
            ``ESS < resample_ess_ratio * M``; the default 1.0 means every step with
            observations. ACSLAM always resamples to its new population P (Eq. 16) on every
            step with observations.
        initial_capacity: landmark slots allocated per particle at reset; the capacity then
            grows by amortised doubling.
        grid_cell: cell size (m) of the spatial index that CESLAM / ACSLAM use to gather the
            landmarks near the robot; None means ``max_range / 2``.
    """

    n_particles: int = 16
    m_min: int = 10
    m_max: int = 20
    var_dx: float = 1e-5
    var_dy: float = 1e-5
    var_dtheta: float = 1.2e-5
    var_dx_per_m: float = 0.0
    var_dy_per_m: float = 0.0
    var_dtheta_per_m: float = 0.0
    var_dtheta_per_rad: float = 0.0
    turn_rate_noise_sd: float = 0.0
    turn_rate_noise_time_constant_s: float = 0.0
    var_range: float = _DEFAULT_VAR_RANGE
    var_bearing: float = _DEFAULT_VAR_BEARING
    p0: float = p0_from_mahalanobis(DEFAULT_GATE_D2, _DEFAULT_VAR_RANGE, _DEFAULT_VAR_BEARING)
    gate_probability: float = DEFAULT_GATE_PROBABILITY
    new_landmark_d2: float = DEFAULT_NEW_LANDMARK_D2
    landmark_existence: bool = True
    existence_hit: float = 2.0
    existence_miss: float = 1.0
    existence_remove: float = -1.5
    existence_max: float = 8.0
    existence_decay: float = 0.005
    max_range: float = 1.10
    fov: float = math.pi
    gate_range_margin: float = 0.05
    gate_bearing_margin: float = 0.05
    min_range: float = 1e-3
    drop_edge_observations: bool = True
    acslam_association_pose_term: bool = False
    known_correspondence: bool = False
    gate_known_correspondence: bool = True
    resample_ess_ratio: float = 1.0
    initial_capacity: int = 16
    grid_cell: float | None = None

    def __post_init__(self) -> None:
        for name in ("n_particles", "m_min", "m_max", "initial_capacity"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"SLAMParams.{name} must be an integer >= 1, got {value!r}")
        if self.m_min > self.m_max:
            raise ValueError(
                f"SLAMParams.m_min must be <= m_max, got m_min={self.m_min}, m_max={self.m_max}"
            )
        for name in ("var_dx", "var_dy", "var_dtheta", "var_dx_per_m", "var_dy_per_m",
                     "var_dtheta_per_m", "var_dtheta_per_rad", "turn_rate_noise_sd",
                     "turn_rate_noise_time_constant_s", "gate_range_margin",
                     "existence_decay",
                     "gate_bearing_margin", "min_range"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"SLAMParams.{name} must be finite and >= 0, got {value!r}")
        for name in ("var_range", "var_bearing", "p0", "max_range", "fov", "existence_hit",
                     "existence_miss", "existence_max"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"SLAMParams.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.gate_probability) and 0.0 < self.gate_probability < 1.0):
            raise ValueError(f"SLAMParams.gate_probability must be in (0, 1), got "
                             f"{self.gate_probability!r}")
        if not (math.isfinite(self.new_landmark_d2)
                and self.new_landmark_d2 >= self.association_d2):
            raise ValueError(
                f"SLAMParams.new_landmark_d2 must be finite and >= the gate's d^2 "
                f"{self.association_d2:.4g} (gate_probability={self.gate_probability!r}), "
                f"got {self.new_landmark_d2!r}")
        if not (math.isfinite(self.existence_remove) and self.existence_remove < 0.0):
            raise ValueError(f"SLAMParams.existence_remove must be finite and < 0 (a new "
                             f"landmark starts at 0), got {self.existence_remove!r}")
        if self.turn_rate_noise_sd > 0.0 and not self.turn_rate_noise_time_constant_s > 0.0:
            raise ValueError(f"SLAMParams.turn_rate_noise_time_constant_s must be > 0 s when "
                             f"turn_rate_noise_sd is > 0 ({self.turn_rate_noise_sd!r}), got "
                             f"{self.turn_rate_noise_time_constant_s!r}")
        if self.fov > 2.0 * math.pi:
            raise ValueError(f"SLAMParams.fov must be <= 2*pi, got {self.fov!r}")
        if not 0.0 <= self.resample_ess_ratio <= 1.0:
            raise ValueError(
                f"SLAMParams.resample_ess_ratio must be in [0, 1], got {self.resample_ess_ratio!r}"
            )
        if self.grid_cell is not None and not (
            math.isfinite(self.grid_cell) and self.grid_cell > 0.0
        ):
            raise ValueError(f"SLAMParams.grid_cell must be None or > 0, got {self.grid_cell!r}")

    # -- presets -------------------------------------------------------------------------

    @classmethod
    def paper(cls, **overrides: Any) -> SLAMParams:
        """The paper preset (Table 1 / Case I): 16 particles, M in [10, 20], 0.1 px^2 motion
        noise, 1.10 m / 180-degree LRF. Keyword arguments override single fields."""
        return replace(cls(), **overrides)

    @classmethod
    def noise_free(cls, **overrides: Any) -> SLAMParams:
        """Case II (no noise anywhere): zero motion noise, and a small but positive R (it
        must stay invertible) with p0 rescaled so the gate stays at the same d^2."""
        var_range, var_bearing = 1e-8, math.radians(0.01) ** 2
        base = cls(
            var_dx=0.0,
            var_dy=0.0,
            var_dtheta=0.0,
            var_range=var_range,
            var_bearing=var_bearing,
            p0=p0_from_mahalanobis(DEFAULT_GATE_D2, var_range, var_bearing),
        )
        return replace(base, **overrides)

    @classmethod
    def mrclam(cls, **overrides: Any) -> SLAMParams:
        """One preset for recordings of the UTIAS MRCLAM kind (a monocular camera measuring
        range and bearing to barcoded posts at 0.5-8.6 m over a 60-degree view, about 1.7
        measurements a second, (v, omega) odometry at 0.02 s steps). Its noise models are
        the measured ones (:func:`acslam_gym.slam.noise.estimate_noise`, rounded, the same
        for every robot and log; docs/results.md):

        * R: range sd 0.11 m, bearing sd 0.9 deg (the camera's inlier noise; MRCLAM's own
          figures are 0.08-0.12 m and 0.6-1.1 deg),
        * the odometry motion model, noise growing with the motion driven and none when the
          robot stands still: heading 0.02 rad^2 per metre and 0.008 rad^2 per radian
          turned (fitted over 10 s windows: the odometry error is correlated in time, and a
          60-degree camera leaves the filter on odometry for seconds at a time), forward
          3e-4 m^2 and lateral 1e-4 m^2 per metre;

        the gate out to 10 m over the camera's 60-degree view (the existence misses need the
        real view), no edge dropping (a point detector, no clipped circle fits), a small
        existence miss (0.2: the camera reports a post in only a fraction of its frames),
        and 64 particles (ACSLAM 40-80), from the pose uncertainty the motion model gives
        over the stretches on odometry between two steps with measurements
        (:func:`acslam_gym.slam.noise.particles_for_heading_coverage`): so that at the end
        of all but about one stretch per log (the 99.9th percentile of about 870 stretches
        a 600 s log: 15-22 s, heading sd 13-15 deg) at least one particle lies within one
        bearing sd (0.9 deg) of the true heading with 95 % probability, 54-62 particles on
        three simulated recordings (docs/results.md); 16 cover only the 90th percentile
        (1.3 s, 3.7 deg), and one stretch the particles miss can split the map for good.

        ACSLAM associates and weighs with the pose term (:attr:`acslam_association_pose_term`):
        the refinement treats the sampled pose as uncertain by the step's motion covariance,
        and on these logs that covariance is not small against R: a 0.02 s step of the
        motion model has a heading variance of 0.25 times the camera's bearing variance
        (median over the steps in motion; 0.16-0.35 for 80 % of them), where a 0.1 s step
        of the paper preset has 0.04 (1.2e-5 rad^2 against (1 deg)^2). So Eq. 6's V alone is
        over-confident at the pose the refinement then moves: true re-observations fall
        outside the gate or get too little weight (docs/results.md, "Recorded logs of the
        MRCLAM kind")."""
        var_range, var_bearing = 0.11**2, math.radians(0.9) ** 2
        base = cls(
            n_particles=64,
            m_min=40,
            m_max=80,
            var_dx=0.0,
            var_dy=0.0,
            var_dtheta=0.0,
            var_dx_per_m=3e-4,
            var_dy_per_m=1e-4,
            var_dtheta_per_m=2e-2,
            var_dtheta_per_rad=8e-3,
            var_range=var_range,
            var_bearing=var_bearing,
            p0=p0_from_mahalanobis(DEFAULT_GATE_D2, var_range, var_bearing),
            max_range=10.0,
            fov=math.radians(60.0),
            drop_edge_observations=False,
            grid_cell=2.0,
            existence_miss=0.2,
            acslam_association_pose_term=True,
        )
        return replace(base, **overrides)

    # -- derived quantities --------------------------------------------------------------

    @property
    def motion_variances(self) -> np.ndarray:
        """Odometry increment noise variances (var_dx, var_dy, var_dtheta), shape (3,)."""
        return np.array([self.var_dx, self.var_dy, self.var_dtheta], dtype=np.float64)

    @property
    def motion_variances_per_m(self) -> np.ndarray:
        """Variances added per metre driven (var_dx_per_m, var_dy_per_m, var_dtheta_per_m)."""
        return np.array([self.var_dx_per_m, self.var_dy_per_m, self.var_dtheta_per_m],
                        dtype=np.float64)

    @property
    def motion_variances_per_rad(self) -> np.ndarray:
        """Variances added per radian turned (0, 0, var_dtheta_per_rad)."""
        return np.array([0.0, 0.0, self.var_dtheta_per_rad], dtype=np.float64)

    @property
    def scaled_motion_noise(self) -> bool:
        """Whether the motion noise grows with the motion (a ``*_per_m`` / ``*_per_rad``
        variance is set)."""
        return bool(self.motion_variances_per_m.any() or self.var_dtheta_per_rad > 0.0)

    @property
    def measurement_noise(self) -> np.ndarray:
        """The filter's assumed measurement covariance R = diag(var_range, var_bearing)."""
        return np.diag([self.var_range, self.var_bearing]).astype(np.float64)

    @property
    def log_p0(self) -> float:
        return math.log(self.p0)

    @property
    def association_d2(self) -> float:
        """The chi-square gate on the Mahalanobis distance^2 of a match (2 dof,
        ``gate_probability``)."""
        return chi2_2dof_quantile(self.gate_probability)

    @property
    def known_gate_d2(self) -> float:
        """The gate on observations of known ids: :attr:`association_d2`, or inf when
        ``gate_known_correspondence`` is off."""
        return self.association_d2 if self.gate_known_correspondence else math.inf

    @property
    def view_range(self) -> float:
        """The range (m) inside which a landmark is expected to be seen (existence misses):
        ``max_range - gate_range_margin`` (a landmark at the edge is seen only in part)."""
        return max(self.max_range - self.gate_range_margin, 0.0)

    @property
    def view_half_fov(self) -> float:
        """The half field of view (rad) inside which a landmark is expected to be seen:
        ``fov / 2 - gate_bearing_margin``."""
        return max(0.5 * self.fov - self.gate_bearing_margin, 0.0)

    @property
    def gate_range(self) -> float:
        """Largest predicted range a gated filter evaluates (m)."""
        return self.max_range + self.gate_range_margin

    @property
    def gate_half_fov(self) -> float:
        """Largest absolute predicted bearing a gated filter evaluates (rad)."""
        return 0.5 * self.fov + self.gate_bearing_margin

    @property
    def cell_size(self) -> float:
        return self.grid_cell if self.grid_cell is not None else 0.5 * self.max_range
