"""Noise models fitted from a recorded log with ground truth (:func:`estimate_noise`).

The filters assume two noise models (:class:`~acslam_gym.slam.params.SLAMParams`): the
measurement noise ``R = diag(var_range, var_bearing)`` (Eq. 5, 11) and the odometry
increment noise ``diag(var_dx, var_dy, var_dtheta)`` per step (Eq. 3). Both can be measured
on a log that has ground-truth poses and landmarks (MRCLAM has motion capture; the
simulator has the truth):

* **Measurements.** Each observation of a known landmark id is compared with the range and
  bearing the true landmark has from the true pose at which the filter processes it (pose
  ``t + 1`` of step ``t``; so the fit includes the log's time quantisation). Robust scale
  first (``1.4826 * MAD``), then observations more than ``outlier_sigmas`` robust sds off
  in range or bearing are counted as outliers and the sds are the plain sds of the rest.
  The range dependence is fitted as ``sd(r) = a + b r`` over range bins. ``R`` for the
  filter is the inlier sd (the filters' R does not depend on range).
* **Motion.** Over windows of ``horizon_s`` (default 1 s, non-overlapping) the composed
  odometry increments are compared with the true relative motion (in the frame of the
  window's first pose). If the per-step errors were independent, the mean square window
  error would be ``k`` times the per-step variance for a window of ``k`` steps; the
  estimate is ``mean(e^2) / k`` per component (bias included). Odometry errors of real
  robots are correlated over time (wheel slip, scale errors), so the per-step variance
  depends on the horizon: 1 s is about the time between two landmark measurements on
  MRCLAM, the span over which the filter must bridge on odometry alone.
* **Odometry motion model.** The same windows, over the longer ``model_horizon_s``
  (default 10 s: a robot with a 60-degree camera goes that long without seeing a
  landmark), fitted as variances per metre driven and per radian turned
  (``E[e^2] = a D + b A`` with ``D``, ``A`` the window's odometry path length and absolute
  turn, non-negative least squares): ``var_dtheta_per_m``, ``var_dtheta_per_rad`` of the
  heading, and ``var_dx_per_m``, ``var_dy_per_m`` over the short ``horizon_s`` windows (over
  long windows the position error is mostly the heading error's, which the heading term
  carries). These are the :class:`~acslam_gym.slam.params.SLAMParams` fields of the motion
  model whose noise grows with the motion (:meth:`NoiseEstimate.apply` with
  ``motion_model=True``).
* **Turn-rate error process** (:func:`turn_rate_noise_fit`, for the batch smoother). Over
  short windows (0.2 s) the heading error of the odometry, less a run-wide scale error on
  the turn (least squares on the window's odometry turn), divided by the window's length is
  a turn-rate error. Its autocovariance over lags of 2 windows and more (so that white
  noise in the ground truth's headings, which reaches lag 1, does not enter), over pairs of
  windows in motion, is fitted as ``sd^2 exp(-lag / tau)`` (log-linear least squares,
  weighted by the covariance; the exact covariances of a process's window means): the
  first-order Gauss-Markov process of
  ``SLAMParams.turn_rate_noise_sd`` and ``turn_rate_noise_time_constant_s``. What the
  process leaves of the lag-0 variance is the white remainder per step.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from acslam_gym.angles import wrap_angle

from .evaluation import FloatArray, compose_poses, range_bearing, relative_poses
from .log import SLAMLog
from .params import DEFAULT_GATE_D2, SLAMParams, p0_from_mahalanobis

_LOG = logging.getLogger(__name__)
_MAD_TO_SD = 1.4826


@dataclass(frozen=True)
class NoiseEstimate:
    """Fitted noise of one log (SI units; sds, not variances, except the motion variances).

    ``range_sd_fit`` / ``bearing_sd_fit`` are ``(a, b)`` of ``sd(r) = a + b r``.
    ``outlier_fraction`` counts observations beyond ``outlier_sigmas`` robust sds;
    ``far_range_fraction`` those off in range by more than 0.5 m. ``var_dx``, ``var_dy``,
    ``var_dtheta`` are per step of ``dt`` (m^2, m^2, rad^2), fitted at ``horizon_s``;
    ``var_dx_per_m``, ``var_dy_per_m`` (m^2 per m, at ``horizon_s``), ``var_dtheta_per_m``
    (rad^2 per m) and ``var_dtheta_per_rad`` (rad^2 per rad, at ``model_horizon_s``) the
    odometry motion model (module docstring). ``turn_rate_noise_sd`` (rad/s),
    ``turn_rate_noise_time_constant_s`` (s), ``turn_rate_white_var`` (rad^2 per step) and
    ``turn_rate_scale_error`` (the run-wide relative error of the odometry's turn) are
    :func:`turn_rate_noise_fit`'s.
    """

    n_observations: int
    range_bias: float
    range_sd: float
    range_sd_fit: tuple[float, float]
    bearing_bias: float
    bearing_sd: float
    bearing_sd_fit: tuple[float, float]
    outlier_fraction: float
    far_range_fraction: float
    outlier_sigmas: float
    range_span: tuple[float, float, float]
    observations_per_s: float
    dt: float
    horizon_s: float
    n_windows: int
    var_dx: float
    var_dy: float
    var_dtheta: float
    model_horizon_s: float = 0.0
    var_dx_per_m: float = 0.0
    var_dy_per_m: float = 0.0
    var_dtheta_per_m: float = 0.0
    var_dtheta_per_rad: float = 0.0
    turn_rate_noise_sd: float = 0.0
    turn_rate_noise_time_constant_s: float = 0.0
    turn_rate_white_var: float = 0.0
    turn_rate_scale_error: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def apply(self, params: SLAMParams, motion_model: bool = False) -> SLAMParams:
        """``params`` with the fitted R and motion noise (:func:`with_noise`): the white
        per-step noise, or with ``motion_model`` the noise that grows with the motion (the
        per-step part set to zero, and the turn-rate error process)."""
        if not motion_model:
            return with_noise(params, self.range_sd, self.bearing_sd,
                              (math.sqrt(self.var_dx), math.sqrt(self.var_dy),
                               math.sqrt(self.var_dtheta)))
        return replace(with_noise(params, self.range_sd, self.bearing_sd, (0.0, 0.0, 0.0)),
                       var_dx_per_m=self.var_dx_per_m, var_dy_per_m=self.var_dy_per_m,
                       var_dtheta_per_m=self.var_dtheta_per_m,
                       var_dtheta_per_rad=self.var_dtheta_per_rad,
                       turn_rate_noise_sd=self.turn_rate_noise_sd,
                       turn_rate_noise_time_constant_s=self.turn_rate_noise_time_constant_s)

    def command_line(self) -> str:
        """The ``acslam replay`` options that set these values."""
        return (f"--measurement-noise {self.range_sd:.4g} {self.bearing_sd:.4g} "
                f"--motion-noise {math.sqrt(self.var_dx):.4g} {math.sqrt(self.var_dy):.4g} "
                f"{math.sqrt(self.var_dtheta):.4g} --turn-rate-noise "
                f"{self.turn_rate_noise_sd:.4g} {self.turn_rate_noise_time_constant_s:.4g}")

    def summary(self) -> str:
        """A few lines for a console report."""
        a, b = self.range_sd_fit
        c, d = self.bearing_sd_fit
        lo, med, hi = self.range_span
        return "\n".join([
            f"measurements: {self.n_observations} ({self.observations_per_s:.2f}/s), ranges "
            f"{lo:.2f}-{hi:.2f} m (median {med:.2f} m)",
            f"  range sd {self.range_sd:.4f} m (= {a:.4f} + {b:.4f} r), bias "
            f"{self.range_bias:+.4f} m",
            f"  bearing sd {math.degrees(self.bearing_sd):.3f} deg (= "
            f"{math.degrees(c):.3f} + {math.degrees(d):.3f} deg/m r), bias "
            f"{math.degrees(self.bearing_bias):+.3f} deg",
            f"  outliers (> {self.outlier_sigmas:g} sd) {100 * self.outlier_fraction:.2f} %, "
            f"off by > 0.5 m in range {100 * self.far_range_fraction:.2f} %",
            f"motion per {self.dt:g} s step (fitted over {self.horizon_s:g} s windows, "
            f"{self.n_windows}): sd dx {math.sqrt(self.var_dx):.3g} m, dy "
            f"{math.sqrt(self.var_dy):.3g} m, dtheta {math.sqrt(self.var_dtheta):.3g} rad",
            f"motion model (heading over {self.model_horizon_s:g} s windows): var_dx_per_m "
            f"{self.var_dx_per_m:.3g}, var_dy_per_m {self.var_dy_per_m:.3g}, "
            f"var_dtheta_per_m {self.var_dtheta_per_m:.3g}, var_dtheta_per_rad "
            f"{self.var_dtheta_per_rad:.3g} (SLAMParams fields)",
            f"turn-rate error (for the smoother): sd {self.turn_rate_noise_sd:.3g} rad/s, "
            f"time constant {self.turn_rate_noise_time_constant_s:.3g} s, white remainder "
            f"{self.turn_rate_white_var:.3g} rad^2 per step, turn scale error "
            f"{self.turn_rate_scale_error:+.3f}",
            f"options: {self.command_line()}",
        ])


def with_noise(params: SLAMParams, range_sd: float | None = None,
               bearing_sd: float | None = None,
               motion_sd: tuple[float, float, float] | None = None) -> SLAMParams:
    """``params`` with the measurement noise sds (m, rad) and / or the per-step odometry
    increment sds (m, m, rad; the white model of Eq. 3: any noise growing with the motion
    is switched off). A new R keeps the new-landmark threshold at the same
    Mahalanobis distance (``p0`` rescaled, :func:`~acslam_gym.slam.params.p0_from_mahalanobis`
    at ``DEFAULT_GATE_D2``)."""
    changes: dict[str, float] = {}
    if (range_sd is None) != (bearing_sd is None):
        raise ValueError("give both range_sd and bearing_sd, or neither")
    if range_sd is not None:
        for name, v in (("range_sd", range_sd), ("bearing_sd", bearing_sd)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        var_r, var_b = float(range_sd) ** 2, float(bearing_sd) ** 2
        changes.update(var_range=var_r, var_bearing=var_b,
                       p0=p0_from_mahalanobis(DEFAULT_GATE_D2, var_r, var_b))
    if motion_sd is not None:
        if len(motion_sd) != 3:
            raise ValueError(f"motion_sd needs 3 values (dx, dy, dtheta), got {motion_sd!r}")
        for name, v in zip(("sd_dx", "sd_dy", "sd_dtheta"), motion_sd, strict=True):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"motion {name} must be finite and >= 0, got {v!r}")
        changes.update(var_dx=float(motion_sd[0]) ** 2, var_dy=float(motion_sd[1]) ** 2,
                       var_dtheta=float(motion_sd[2]) ** 2, var_dx_per_m=0.0,
                       var_dy_per_m=0.0, var_dtheta_per_m=0.0, var_dtheta_per_rad=0.0,
                       turn_rate_noise_sd=0.0, turn_rate_noise_time_constant_s=0.0)
    return replace(params, **changes)


def measurement_residuals(log: SLAMLog) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(true range, range error, bearing error) of every observation of a known landmark."""
    if log.true_poses is None or log.true_landmarks is None or log.obs_id is None:
        raise ValueError("estimating the measurement noise needs a log with true poses, true "
                         "landmarks and observation ids")
    ids = log.true_landmark_ids
    if ids is None:
        ids = np.arange(log.true_landmarks.shape[0])
    index = {int(i): k for k, i in enumerate(ids)}
    known = np.array([int(i) in index for i in log.obs_id], dtype=bool)
    if not known.any():
        raise ValueError("no observation has the id of a true landmark")
    rows = np.array([index[int(i)] for i in log.obs_id[known]], dtype=np.int64)
    poses = log.true_poses[log.obs_step[known] + 1]
    z = range_bearing(poses, log.true_landmarks[rows])
    e_r = log.obs_range[known] - z[:, 0]
    e_b = wrap_angle(log.obs_bearing[known] - z[:, 1])
    return z[:, 0], e_r, np.asarray(e_b)


def _robust_sd(e: FloatArray) -> tuple[float, float]:
    med = float(np.median(e))
    return med, _MAD_TO_SD * float(np.median(np.abs(e - med)))


def _sd_line(r: FloatArray, e: FloatArray, n_bins: int = 8) -> tuple[float, float]:
    """``(a, b)`` of a weighted line ``sd = a + b r`` through per-bin sds (equal-count bins)."""
    if r.size < 4 * n_bins:
        return float(np.std(e)), 0.0
    edges = np.quantile(r, np.linspace(0.0, 1.0, n_bins + 1))
    centres, sds, counts = [], [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        m = (r >= lo) & (r <= hi)
        if m.sum() >= 3:
            centres.append(float(np.mean(r[m])))
            sds.append(float(np.std(e[m])))
            counts.append(int(m.sum()))
    b, a = np.polyfit(centres, sds, 1, w=np.sqrt(counts))
    return float(a), float(b)


def motion_window_errors(log: SLAMLog, k: int) -> FloatArray:
    """(W, 3) errors (true minus odometry) of the relative motion over windows of ``k`` steps,
    in the frame of each window's first true pose."""
    if log.true_poses is None:
        raise ValueError("estimating the motion noise needs a log with true poses")
    n_win = log.n_steps // k
    if n_win < 1:
        raise ValueError(f"the log has {log.n_steps} steps, fewer than one window of {k}")
    starts = np.arange(n_win) * k
    rel = np.zeros((n_win, 3))
    for j in range(k):
        rel = compose_poses(rel, log.odometry[starts + j])
    err = relative_poses(log.true_poses[starts], log.true_poses[starts + k]) - rel
    err[:, 2] = wrap_angle(err[:, 2])
    return err


def motion_model_fit(log: SLAMLog, k: int) -> tuple[FloatArray, FloatArray]:
    """Per component, the variances ``(per metre driven, per radian turned)`` that fit the
    squared errors of the ``k``-step windows (:func:`motion_window_errors`) as ``a D + b A``
    (non-negative least squares; ``D``, ``A`` the window's odometry path length and absolute
    turn). Returns ``(per_m (3,), per_rad (3,))``."""
    from scipy.optimize import nnls

    err = motion_window_errors(log, k)
    n = err.shape[0]
    starts = np.arange(n) * k
    odo = log.odometry[: n * k]
    design = np.column_stack([np.add.reduceat(np.hypot(odo[:, 0], odo[:, 1]), starts),
                              np.add.reduceat(np.abs(odo[:, 2]), starts)])
    per_m, per_rad = np.zeros(3), np.zeros(3)
    if not design.any():
        return per_m, per_rad
    for c in range(3):
        coef, _ = nnls(design, err[:, c] ** 2)
        per_m[c], per_rad[c] = coef
    return per_m, per_rad


@dataclass(frozen=True)
class TurnRateFit:
    """:func:`turn_rate_noise_fit`'s result (rad/s, s, rad^2 per step, relative)."""

    sd: float
    time_constant_s: float
    white_var: float
    scale_error: float
    window_s: float
    lags: FloatArray  # (L,) in s
    autocovariance: FloatArray  # (L,) in (rad/s)^2


def turn_rate_noise_fit(log: SLAMLog, window_s: float = 0.2, max_lag_s: float = 6.0
                        ) -> TurnRateFit:
    """Fit the odometry's turn-rate error as a first-order Gauss-Markov process against
    the log's true headings (module docstring). Needs true poses and a log of at least
    ``max_lag_s`` plus a few windows."""
    if log.true_poses is None:
        raise ValueError("estimating the turn-rate noise needs a log with true poses")
    for name, value in (("window_s", window_s), ("max_lag_s", max_lag_s)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be > 0, got {value!r}")
    k = max(1, int(round(window_s / log.dt)))
    n = log.n_steps // k
    n_lags = int(round(max_lag_s / (k * log.dt))) + 1
    if n_lags < 4 or n < 4 * n_lags:
        raise ValueError(f"the log has {n} windows of {k * log.dt:g} s, too few for lags up "
                         f"to {max_lag_s:g} s (needs {4 * n_lags} and max_lag_s >= 3 windows)")
    odo = log.odometry[: n * k].reshape(n, k, 3)
    heading = log.true_poses[: n * k + 1: k, 2]
    turn = odo[:, :, 2].sum(axis=1)
    err = wrap_angle(np.diff(heading) - turn)
    moving = (np.abs(odo).sum(axis=2) > 0.0).all(axis=1)
    if moving.sum() < 2 * n_lags or not np.any(turn[moving]):
        raise ValueError("the log has too few windows in motion to fit the turn-rate noise")
    scale = float(np.sum(err[moving] * turn[moving]) / np.sum(turn[moving] ** 2))
    window = k * log.dt
    rate = (err - scale * turn) / window
    cov = np.zeros(n_lags)
    for lag in range(n_lags):
        both = moving[: n - lag] & moving[lag:]
        cov[lag] = float(np.mean(rate[: n - lag][both] * rate[lag:][both]))
    lags = np.arange(n_lags) * window
    use = (np.arange(n_lags) >= 2) & (cov > 0.0)
    sd, tau, lag0 = 0.0, 0.0, 0.0  # lag0: the process's share of the lag-0 covariance
    if use.sum() >= 2:
        design = np.column_stack([np.ones(int(use.sum())), lags[use]]) * cov[use, None]
        intercept, slope = np.linalg.lstsq(design, np.log(cov[use]) * cov[use], rcond=None)[0]
        if slope < 0.0:
            tau = -1.0 / float(slope)
            x = window / tau  # window means of the process: their exact covariances
            sd = math.sqrt(math.exp(intercept) / (2.0 * math.sinh(0.5 * x) / x) ** 2)
            lag0 = sd * sd * 2.0 * (x - 1.0 + math.exp(-x)) / (x * x)
    white = max(cov[0] - lag0, 0.0) * window * window / k
    return TurnRateFit(float(sd), float(tau), float(white), scale, window, lags, cov)


def estimate_noise(log: SLAMLog, horizon_s: float = 1.0,
                   outlier_sigmas: float = 5.0, model_horizon_s: float = 10.0) -> NoiseEstimate:
    """Fit the measurement and motion noise of ``log`` against its ground truth (module
    docstring). Needs true poses, true landmarks and observation ids."""
    for name, value in (("horizon_s", horizon_s), ("model_horizon_s", model_horizon_s)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be > 0, got {value!r}")
    if not outlier_sigmas > 0.0:
        raise ValueError(f"outlier_sigmas must be > 0, got {outlier_sigmas!r}")
    r, e_r, e_b = measurement_residuals(log)
    mr, sr = _robust_sd(e_r)
    mb, sb = _robust_sd(e_b)
    inlier = (np.abs(e_r - mr) <= outlier_sigmas * max(sr, 1e-12)) & \
        (np.abs(e_b - mb) <= outlier_sigmas * max(sb, 1e-12))
    ri, er, eb = r[inlier], e_r[inlier], e_b[inlier]
    k = max(1, int(round(horizon_s / log.dt)))
    err = motion_window_errors(log, k)
    var = np.mean(err * err, axis=0) / k
    short_per_m, _ = motion_model_fit(log, k)
    k_model = max(1, min(int(round(model_horizon_s / log.dt)), log.n_steps))
    long_per_m, long_per_rad = motion_model_fit(log, k_model)
    duration = float(log.times[-1] - log.times[0])
    try:
        turn_rate = turn_rate_noise_fit(log)
    except ValueError as exc:  # a short log: the rest of the estimate still holds
        _LOG.warning("no turn-rate noise fit: %s", exc)
        turn_rate = TurnRateFit(0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(0), np.zeros(0))
    return NoiseEstimate(
        n_observations=int(r.size),
        range_bias=float(np.mean(er)),
        range_sd=float(np.std(er)),
        range_sd_fit=_sd_line(ri, er),
        bearing_bias=float(np.mean(eb)),
        bearing_sd=float(np.std(eb)),
        bearing_sd_fit=_sd_line(ri, eb),
        outlier_fraction=float(1.0 - inlier.mean()),
        far_range_fraction=float(np.mean(np.abs(e_r) > 0.5)),
        outlier_sigmas=float(outlier_sigmas),
        range_span=(float(r.min()), float(np.median(r)), float(r.max())),
        observations_per_s=float(r.size / duration) if duration > 0 else float("nan"),
        dt=log.dt,
        horizon_s=k * log.dt,
        n_windows=int(err.shape[0]),
        var_dx=float(var[0]),
        var_dy=float(var[1]),
        var_dtheta=float(var[2]),
        model_horizon_s=k_model * log.dt,
        var_dx_per_m=float(short_per_m[0]),
        var_dy_per_m=float(short_per_m[1]),
        var_dtheta_per_m=float(long_per_m[2]),
        var_dtheta_per_rad=float(long_per_rad[2]),
        turn_rate_noise_sd=turn_rate.sd,
        turn_rate_noise_time_constant_s=turn_rate.time_constant_s,
        turn_rate_white_var=turn_rate.white_var,
        turn_rate_scale_error=turn_rate.scale_error,
    )


def particles_for_heading_coverage(logs: list[SLAMLog], params: SLAMParams,
                                   quantile: float | None = None,
                                   confidence: float = 0.95) -> dict[str, float]:
    """How many particles the pose uncertainty of ``logs`` asks for under ``params``'
    motion model.

    Between two steps with measurements a filter runs on odometry alone; over such a
    stretch the heading variance the motion model gives (Eq. 3's variances summed along it:
    ``var_dtheta`` per step, ``var_dtheta_per_m`` per metre driven, ``var_dtheta_per_rad``
    per radian turned) grows to ``sd_theta^2``. At the ``quantile`` of the stretches of all
    logs (default ``1 - 1 / (stretches per log)``: all but about one stretch per log are
    covered, since one stretch the particles miss can split the map for good), a particle
    drawn from that spread lies within one bearing sd ``sd_b`` of the true heading with
    probability ``p = erf(sd_b / (sqrt(2) sd_theta))``; ``particles`` is the count that has
    at least one there with probability ``confidence``, ``ln(1 - confidence) / ln(1 -
    p)``. Returns that and ``quantile``, ``gap_s`` (the same quantile of the stretches'
    durations), ``heading_sd_rad``, ``p``, ``stretches``."""
    if (quantile is not None and not 0.0 < quantile < 1.0) or not 0.0 < confidence < 1.0:
        raise ValueError(f"quantile and confidence must be in (0, 1), got {quantile!r} and "
                         f"{confidence!r}")
    gaps, variances = [], []
    for log in logs:
        steps = np.unique(log.obs_step)
        if steps.size < 2:
            continue
        od = log.odometry
        path = np.concatenate([[0.0], np.cumsum(np.hypot(od[:, 0], od[:, 1]))])
        turn = np.concatenate([[0.0], np.cumsum(np.abs(od[:, 2]))])
        n = np.diff(steps)
        gaps.append(n * log.dt)
        variances.append(params.var_dtheta * n + params.var_dtheta_per_m * np.diff(path[steps])
                         + params.var_dtheta_per_rad * np.diff(turn[steps]))
    if not gaps:
        raise ValueError("need a log with measurements on at least two steps")
    n_gaps = sum(g.size for g in gaps)
    if quantile is None:
        quantile = 1.0 - len(gaps) / n_gaps
    sd = math.sqrt(float(np.quantile(np.concatenate(variances), quantile)))
    p = math.erf(math.sqrt(params.var_bearing) / (math.sqrt(2.0) * sd)) if sd > 0 else 1.0
    n_needed = 1.0 if p >= 1.0 else math.log1p(-confidence) / math.log1p(-p)
    return {"particles": n_needed, "quantile": quantile,
            "gap_s": float(np.quantile(np.concatenate(gaps), quantile)),
            "heading_sd_rad": sd, "p": p, "stretches": n_gaps}
