"""Standard SLAM metrics and formats for a filter run against ground truth.

* **TUM trajectories** (:func:`write_tum`): one line per pose, ``timestamp tx ty tz qx qy qz
  qw`` (the TUM RGB-D benchmark format that ``evo`` and most SLAM tools read), planar poses
  with ``tz = 0`` and the heading as a rotation about z.
* **Absolute and relative pose error** (:func:`trajectory_errors`) computed with the ``evo``
  package (``pip install "acslam-gym[eval]"``): APE of the translation (no alignment: the
  filters start at the true initial pose and estimate in the world frame, so an alignment
  would hide drift), RPE of the translation and of the heading over pose pairs
  ``rpe_delta_m`` metres of travel apart. Beside them the paper's "average localization
  error" (mean position error over all poses) and the position RMSE.
* **Aligned position error** (:func:`se2_alignment`): the position RMSE after the rigid
  planar motion that fits the estimate best onto the truth (least squares, Umeyama without
  scale: what ``evo_ape --align`` reports for a planar run), with that motion's rotation.
  Next to the unaligned APE it separates a map built in a turned or shifted frame (small
  aligned error, large rotation) from one whose shape is wrong; it is a diagnostic, the
  unaligned error stays the measure, since the filters know the initial pose.
* **Odometry-only baseline** (:func:`dead_reckoning`): the log's increments composed from
  the true initial pose; a filter's RMSE divided by this one's says how much the map helps.
* **Paired comparison** (:func:`paired_ratio`): one filter's per-run errors against
  another's on the same logs, as a ratio with a confidence interval and the smallest ratio
  the runs could detect.
* **Map error** (:func:`map_errors`): estimated against true landmark count, the mean
  nearest-match distance from every estimated landmark to the true ones, and a one-to-one
  (Hungarian, :func:`scipy.optimize.linear_sum_assignment`) matching of the two sets: the
  mean distance of the matched pairs, with the landmarks left unmatched on each side.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from acslam_gym.angles import wrap_angle

from .log import SLAMLog

FloatArray = NDArray[np.float64]

EVAL_EXTRA_HINT = 'the evo package is needed for APE / RPE: pip install "acslam-gym[eval]"'
_LOG = logging.getLogger(__name__)


def compose_poses(poses: FloatArray, increments: FloatArray) -> FloatArray:
    """Robot-frame increments (N, 3) applied to world poses (N, 3), batched (Eq. 3, no
    noise)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return np.column_stack([poses[:, 0] + c * increments[:, 0] - s * increments[:, 1],
                            poses[:, 1] + s * increments[:, 0] + c * increments[:, 1],
                            wrap_angle(poses[:, 2] + increments[:, 2])])


def relative_poses(a: FloatArray, b: FloatArray) -> FloatArray:
    """Poses (N, 3) of ``b`` in the frames of ``a`` (the inverse of :func:`compose_poses`)."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[:, 2] - a[:, 2])])


def range_bearing(poses: FloatArray, points: FloatArray) -> FloatArray:
    """(N, 2) range and bearing of points (N, 2) from poses (N, 3) (Eq. 4), batched."""
    dx, dy = points[:, 0] - poses[:, 0], points[:, 1] - poses[:, 1]
    return np.column_stack([np.hypot(dx, dy), wrap_angle(np.arctan2(dy, dx) - poses[:, 2])])


def dead_reckoning(log: SLAMLog) -> FloatArray:
    """(T + 1, 3) poses of the odometry alone, from the log's initial pose."""
    out = np.empty((log.n_steps + 1, 3))
    out[0] = log.initial_pose()
    for t in range(log.n_steps):
        out[t + 1] = compose_poses(out[t : t + 1], log.odometry[t : t + 1])[0]
    return out


def tum_rows(times: ArrayLike, poses: ArrayLike) -> FloatArray:
    """(T, 8) TUM rows ``t x y z qx qy qz qw`` of planar poses (T, 3)."""
    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or t.shape != (p.shape[0],):
        raise ValueError(f"need times (T,) and poses (T, 3), got {t.shape} and {p.shape}")
    half = 0.5 * p[:, 2]
    zeros = np.zeros_like(half)
    return np.column_stack([t, p[:, 0], p[:, 1], zeros, zeros, zeros, np.sin(half),
                            np.cos(half)])


def write_tum(path: str | Path, times: ArrayLike, poses: ArrayLike) -> Path:
    """Write planar poses (T, 3) with their time stamps as a TUM trajectory file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, tum_rows(times, poses), fmt="%.6f")
    return path


def _evo_trajectory(times: FloatArray, poses: FloatArray) -> Any:
    from evo.core.trajectory import PoseTrajectory3D

    rows = tum_rows(times, poses)
    quat_wxyz = rows[:, [7, 4, 5, 6]]
    return PoseTrajectory3D(positions_xyz=rows[:, 1:4], orientations_quat_wxyz=quat_wxyz,
                            timestamps=rows[:, 0])


def se2_alignment(estimate: ArrayLike, truth: ArrayLike) -> dict[str, float]:
    """The rigid planar motion (rotation ``R(phi)``, translation ``t``) minimising
    ``sum |R p_i + t - q_i|^2`` over the positions ``p_i`` of ``estimate`` and ``q_i`` of
    ``truth`` (both (T, >= 2)): ``phi = atan2(sum(p~ x q~), sum(p~ . q~))`` of the centred
    positions, ``t = mean(q) - R mean(p)``. Keys ``ape_aligned_rmse_m`` (the position RMSE
    after it), ``alignment_rotation_deg`` (|phi|, in [0, 180]: how far the frame is turned) and
    ``alignment_translation_m`` (|t|)."""
    p = np.asarray(estimate, dtype=np.float64)
    q = np.asarray(truth, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 2 or p.shape != q.shape or p.shape[0] == 0:
        raise ValueError(f"estimate {p.shape} and truth {q.shape} must be the same (T, >= 2) "
                         "shape with T >= 1")
    p, q = p[:, :2], q[:, :2]
    pm, qm = p.mean(axis=0), q.mean(axis=0)
    pc, qc = p - pm, q - qm
    phi = math.atan2(float(np.sum(pc[:, 0] * qc[:, 1] - pc[:, 1] * qc[:, 0])),
                     float(np.sum(pc[:, 0] * qc[:, 0] + pc[:, 1] * qc[:, 1])))
    c, s = math.cos(phi), math.sin(phi)
    rot = np.array([[c, -s], [s, c]])
    t = qm - rot @ pm
    d = p @ rot.T + t - q
    return {"ape_aligned_rmse_m": float(np.sqrt(np.mean(np.sum(d * d, axis=1)))),
            "alignment_rotation_deg": abs(math.degrees(phi)),
            "alignment_translation_m": float(np.hypot(t[0], t[1]))}


def trajectory_errors(times: ArrayLike, estimate: ArrayLike, truth: ArrayLike,
                      rpe_delta_m: float = 1.0) -> dict[str, float]:
    """APE / RPE (evo) and the paper's mean position error of ``estimate`` against ``truth``
    (both (T, 3) at ``times``). Keys: ``mean_position_error_m``, ``position_rmse_m``,
    ``ape_rmse_m``, ``ape_mean_m``, ``ape_median_m``, ``ape_max_m``, ``rpe_trans_rmse_m``,
    ``rpe_trans_mean_m``, ``rpe_rot_rmse_deg`` (RPE ``None`` when the run travels less than
    ``rpe_delta_m``), and those of :func:`se2_alignment`."""
    try:
        from evo.core import metrics
    except ImportError as exc:
        raise ImportError(EVAL_EXTRA_HINT) from exc
    t = np.asarray(times, dtype=np.float64)
    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(truth, dtype=np.float64)
    if est.shape != ref.shape or est.shape[0] != t.shape[0]:
        raise ValueError(f"times {t.shape}, estimate {est.shape} and truth {ref.shape} differ")
    d = np.hypot(est[:, 0] - ref[:, 0], est[:, 1] - ref[:, 1])
    out: dict[str, Any] = {"mean_position_error_m": float(d.mean()),
                           "position_rmse_m": float(np.sqrt(np.mean(d * d)))}
    out.update(se2_alignment(est, ref))
    traj_est, traj_ref = _evo_trajectory(t, est), _evo_trajectory(t, ref)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    stats = ape.get_all_statistics()
    out.update(ape_rmse_m=float(stats["rmse"]), ape_mean_m=float(stats["mean"]),
               ape_median_m=float(stats["median"]), ape_max_m=float(stats["max"]))
    out.update(rpe_trans_rmse_m=None, rpe_trans_mean_m=None, rpe_rot_rmse_deg=None,
               rpe_delta_m=float(rpe_delta_m))
    travel = float(np.sum(np.hypot(*np.diff(ref[:, :2], axis=0).T)))
    if travel > 2.0 * rpe_delta_m:
        try:
            for relation, keys in ((metrics.PoseRelation.translation_part,
                                    ("rpe_trans_rmse_m", "rpe_trans_mean_m")),
                                   (metrics.PoseRelation.rotation_angle_deg,
                                    ("rpe_rot_rmse_deg", None))):
                rpe = metrics.RPE(relation, delta=rpe_delta_m, delta_unit=metrics.Unit.meters,
                                  all_pairs=False)
                rpe.process_data((traj_ref, traj_est))
                s = rpe.get_all_statistics()
                out[keys[0]] = float(s["rmse"])
                if keys[1] is not None:
                    out[keys[1]] = float(s["mean"])
        except metrics.MetricsException:
            pass
    return out


def map_errors(estimated: ArrayLike, true: ArrayLike | None) -> dict[str, Any]:
    """Landmark count and map error of an estimated map (K, 2) against the true one (L, 2).

    ``nearest_match_m``: mean distance from each estimated landmark to its nearest true one;
    ``hungarian_mean_m``: mean distance of the one-to-one (Hungarian) matched pairs
    (``min(K, L)`` of them); ``unmatched_estimated`` / ``unmatched_true``: what is left on
    each side (duplicates or spurious landmarks / landmarks never mapped).
    """
    est = np.asarray(estimated, dtype=np.float64).reshape(-1, 2)
    out: dict[str, Any] = {"estimated_landmarks": int(est.shape[0]), "true_landmarks": None,
                           "landmark_ratio": None, "nearest_match_m": None,
                           "hungarian_mean_m": None, "hungarian_rmse_m": None,
                           "unmatched_estimated": None, "unmatched_true": None}
    if true is None:
        return out
    ref = np.asarray(true, dtype=np.float64).reshape(-1, 2)
    out["true_landmarks"] = int(ref.shape[0])
    if ref.shape[0]:
        out["landmark_ratio"] = est.shape[0] / ref.shape[0]
    if est.shape[0] == 0 or ref.shape[0] == 0:
        out["unmatched_estimated"], out["unmatched_true"] = int(est.shape[0]), int(ref.shape[0])
        return out
    dist = np.hypot(est[:, None, 0] - ref[None, :, 0], est[:, None, 1] - ref[None, :, 1])
    out["nearest_match_m"] = float(dist.min(axis=1).mean())
    rows, cols = linear_sum_assignment(dist)
    matched = dist[rows, cols]
    out["hungarian_mean_m"] = float(matched.mean())
    out["hungarian_rmse_m"] = float(np.sqrt(np.mean(matched * matched)))
    out["unmatched_estimated"] = int(est.shape[0] - rows.size)
    out["unmatched_true"] = int(ref.shape[0] - rows.size)
    return out


def run_report(log: SLAMLog, times: ArrayLike, best: ArrayLike, landmarks: ArrayLike,
               odometry_poses: FloatArray | None = None,
               rpe_delta_m: float = 1.0, standard_metrics: bool = True) -> dict[str, Any]:
    """Every metric of one run on ``log`` (None-valued where the log has no ground truth):
    :func:`trajectory_errors` of the best-particle trajectory (without evo's APE / RPE,
    None then, when not ``standard_metrics``), the same RMSE of dead reckoning and the
    ratio of the two, and :func:`map_errors`."""
    out: dict[str, Any] = {}
    if log.true_poses is not None:
        n = np.asarray(best).shape[0]
        truth = log.true_poses[:n]
        try:
            if not standard_metrics:
                raise ImportError
            out.update(trajectory_errors(times, best, truth, rpe_delta_m))
        except ImportError:
            if standard_metrics:
                _LOG.warning("%s; APE / RPE left out", EVAL_EXTRA_HINT)
            d = np.hypot(*(np.asarray(best)[:, :2] - truth[:, :2]).T)
            out.update(mean_position_error_m=float(d.mean()),
                       position_rmse_m=float(np.sqrt(np.mean(d * d))), ape_rmse_m=None,
                       rpe_trans_rmse_m=None, rpe_rot_rmse_deg=None)
            out.update(se2_alignment(best, truth))
        odo = dead_reckoning(log)[:n] if odometry_poses is None else odometry_poses[:n]
        d = np.hypot(*(odo[:, :2] - truth[:, :2]).T)
        out["odometry_rmse_m"] = float(np.sqrt(np.mean(d * d)))
        out["rmse_over_odometry"] = (out["position_rmse_m"] / out["odometry_rmse_m"]
                                     if out["odometry_rmse_m"] > 0 else None)
    out.update(map_errors(landmarks, log.true_landmarks))
    return out


def paired_ratio(errors: ArrayLike, reference: ArrayLike, level: float = 0.95,
                 power: float = 0.8) -> dict[str, float]:
    """How ``errors`` compare with ``reference`` run by run (the same logs, paired).

    The per-run log ratio ``log(errors_i / reference_i)`` is averaged; its Student-t
    interval at ``level`` gives ``ratio`` (the geometric mean of the per-run ratios) with
    ``ci_low`` / ``ci_high``. ``detectable_ratio`` is the smallest effect the runs could
    detect: the ratio below 1 that a two-sided paired t-test at ``1 - level`` finds with
    probability ``power`` given the observed spread of the log ratios ``s``,
    ``exp(-(t_{1-a/2} + t_power) s / sqrt(n))``. A ratio outside ``[ci_low, ci_high]`` is
    excluded by the runs at that level.
    """
    from scipy import stats

    a = np.asarray(errors, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1 or a.size < 2:
        raise ValueError(f"need two paired 1-D samples of >= 2 runs, got {a.shape} and "
                         f"{b.shape}")
    if not ((a > 0).all() and (b > 0).all()):
        raise ValueError("errors must be > 0 to take ratios")
    lr = np.log(a / b)
    n = lr.size
    mean, sd = float(lr.mean()), float(lr.std(ddof=1))
    t = float(stats.t.ppf(0.5 + level / 2.0, n - 1))
    half = t * sd / np.sqrt(n)
    mde = (t + float(stats.t.ppf(power, n - 1))) * sd / np.sqrt(n)
    return {"runs": n, "ratio": float(np.exp(mean)), "ci_low": float(np.exp(mean - half)),
            "ci_high": float(np.exp(mean + half)), "level": level,
            "ratio_of_means": float(a.mean() / b.mean()),
            "detectable_ratio": float(np.exp(-mde)), "power": power}
