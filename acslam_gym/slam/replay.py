"""Filters over recorded logs, with standard metrics (``acslam replay``).

The command line is ``acslam_gym.scripts.replay``; this module does the work and never
prints. ``fmt="mrclam"`` reads the UTIAS MRCLAM text files of a robot (:mod:`.mrclam`);
``fmt="npz"`` reads a :class:`~acslam_gym.slam.log.SLAMLog` file: ``dataset_dir`` is either
the ``.npz`` itself or a directory holding ``RobotN.npz`` (or ``robotN.npz``, or exactly
one ``.npz``).

Parameters (:func:`configure`): :meth:`SLAMParams.mrclam` for MRCLAM logs,
:meth:`SLAMParams.paper` for ``.npz`` logs, then the particle count, the correspondence
mode, the measurement noise (range and bearing sd, m and rad; the new-landmark threshold
keeps its Mahalanobis distance) and the motion noise (sd per step of the log of the
odometry increment's x, y and heading: m, m, rad).

A run document (:func:`replay_one`, :func:`replay`) has ``trajectory`` (rows ``[time, x,
y, theta]`` of the best particle, pose 0 included), ``mean_trajectory`` (the weighted mean),
the metrics of :func:`acslam_gym.slam.evaluation.run_report` (``rmse_m``: position RMSE
against the ground truth at the same times; the paper's mean position error; APE / RPE
from evo; the RMSE over odometry-only dead reckoning; estimated / true landmark count and
map error; ``None`` where the log has no ground truth), the filter, the particle settings
and the mean population, the step count, the runtime and the parameters.
:func:`summarise` and :func:`results_markdown` make the results table of many runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from acslam_gym.stats import detectable_difference

from .evaluation import run_report
from .filters import make_filter
from .log import SLAMLog, run_filter_on_log
from .mrclam import DEFAULT_DT, ROBOT_IDS, load_mrclam_log
from .noise import with_noise
from .params import SLAMParams

if TYPE_CHECKING:
    from .smoother import SmootherResult


def _find_npz(path: Path, robot: int) -> Path:
    if path.is_file():
        return path
    if not path.is_dir():
        raise FileNotFoundError(f"no such .npz file or directory: {path}")
    for name in (f"Robot{robot}.npz", f"robot{robot}.npz"):
        if (path / name).is_file():
            return path / name
    found = sorted(path.glob("*.npz"))
    if len(found) == 1:
        return found[0]
    raise FileNotFoundError(f"{path}: expected Robot{robot}.npz or exactly one .npz file, "
                            f"found {[p.name for p in found]}")


def available_robots(fmt: str, dataset_dir: Path) -> list[int]:
    """The robots 1-5 whose log files ``dataset_dir`` holds."""
    if fmt == "mrclam":
        found = [r for r in sorted(ROBOT_IDS) if (dataset_dir / f"Robot{r}_Odometry.dat").is_file()]
    elif dataset_dir.is_file():
        found = [1]
    else:
        found = [r for r in sorted(ROBOT_IDS)
                 if (dataset_dir / f"Robot{r}.npz").is_file()
                 or (dataset_dir / f"robot{r}.npz").is_file()]
    if not found:
        raise FileNotFoundError(f"{dataset_dir}: no robot log found (--all-robots)")
    return found


def load_log(fmt: str, dataset_dir: Path, robot: int, dt: float = DEFAULT_DT,
             max_steps: int | None = None,
             unknown_barcodes: str = "error") -> tuple[SLAMLog, SLAMParams]:
    """The log to replay and the parameter preset that suits its source."""
    if fmt == "mrclam":
        return load_mrclam_log(dataset_dir, robot, dt=dt, max_steps=max_steps,
                               unknown_barcodes=unknown_barcodes), SLAMParams.mrclam()
    log = SLAMLog.load(_find_npz(dataset_dir, robot))
    if max_steps is not None:
        log = log.truncated(max_steps)
    return log, SLAMParams.paper()


def configure(params: SLAMParams, *, particles: int | None = None,
              known_correspondence: bool = False,
              measurement_noise: Sequence[float] | None = None,
              motion_noise: Sequence[float] | None = None,
              population: Sequence[int] | None = None,
              turn_rate_noise: Sequence[float] | None = None) -> SLAMParams:
    """``params`` with a particle count, ACSLAM's population range ``population`` (m_min,
    m_max), the correspondence mode and the noise models (``measurement_noise``: range and
    bearing sd; ``motion_noise``: per-step sds of x, y, heading, a white model;
    :func:`acslam_gym.slam.noise.with_noise`; ``turn_rate_noise``: the smoother's turn-rate
    error process, sd and time constant, applied last)."""
    overrides: dict[str, Any] = {"known_correspondence": bool(known_correspondence)}
    if particles is not None:
        overrides["n_particles"] = int(particles)
    if population is not None:
        overrides["m_min"], overrides["m_max"] = (int(m) for m in population)
    params = replace(params, **overrides)
    if measurement_noise is not None:
        params = with_noise(params, *measurement_noise)
    if motion_noise is not None:
        params = with_noise(params, motion_sd=tuple(motion_noise))
    if turn_rate_noise is not None:
        sd, tau = (float(v) for v in turn_rate_noise)
        params = replace(params, turn_rate_noise_sd=sd, turn_rate_noise_time_constant_s=tau)
    return params


def _jsonable_params(params: SLAMParams) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in asdict(params).items()}


def replay_one(log: SLAMLog, params: SLAMParams, name: str, seed: int,
               rpe_delta_m: float = 1.0, odometry_poses: np.ndarray | None = None,
               standard_metrics: bool = True) -> dict[str, Any]:
    """Run filter ``name`` once over ``log`` with ``numpy.random.default_rng(seed)``; the
    run document (module docstring; APE / RPE None unless ``standard_metrics``). ``name``
    :data:`SMOOTHER` runs :func:`acslam_gym.slam.smoother.smooth_log` instead (no seed)."""
    if name == SMOOTHER:
        return _smoother_one(log, params, rpe_delta_m, odometry_poses, standard_metrics)
    filt = make_filter(name, params)
    result = run_filter_on_log(filt, log, rng=np.random.default_rng(seed))
    steps = int(result.step_seconds.shape[0])
    report = run_report(log, result.times, result.best, result.landmarks, odometry_poses,
                        rpe_delta_m, standard_metrics)
    mean_particles = float(result.n_particles.mean()) if steps else float(filt.n_particles)
    particles = {"particles": params.n_particles, "m_min": params.m_min, "m_max": params.m_max,
                 "mean_particles": mean_particles}
    return _document(filt.name, particles, log, params, steps, result.runtime_s, report,
                     np.column_stack([result.times, result.best]).tolist(),
                     np.column_stack([result.times, result.mean]).tolist(), {})


def _document(name: str, particles: dict[str, Any], log: SLAMLog, params: SLAMParams,
              steps: int, runtime_s: float, report: dict[str, Any], trajectory: list[Any],
              mean_trajectory: list[Any], extra: dict[str, Any]) -> dict[str, Any]:
    """A run document (module docstring) from its parts."""
    rmse = report.get("position_rmse_m")
    return {
        "filter": name,
        **particles,
        "known_correspondence": params.known_correspondence,
        "n_steps": steps,
        "dt": log.dt,
        "runtime_s": runtime_s,
        "ms_per_step": 1e3 * runtime_s / steps if steps else 0.0,
        "rmse_m": rmse,
        "rmse_cm": None if rmse is None else 100.0 * rmse,
        **report,
        **extra,
        "trajectory": trajectory,
        "mean_trajectory": mean_trajectory,
        "params": _jsonable_params(params),
    }


#: The estimator name of the batch smoother (:mod:`acslam_gym.slam.smoother`) in a replay.
SMOOTHER = "smoother"


#: The estimator name of the joint smoother over every robot of a recording
#: (:func:`acslam_gym.slam.smoother.smooth_logs`).
JOINT_SMOOTHER = "smoother-joint"


def _smoother_one(log: SLAMLog, params: SLAMParams, rpe_delta_m: float,
                  odometry_poses: np.ndarray | None, standard_metrics: bool) -> dict[str, Any]:
    """The run document of the batch smoother on ``log``."""
    from .smoother import smooth_log

    return _smoother_document(SMOOTHER, log, params, smooth_log(log, params), rpe_delta_m,
                              odometry_poses, standard_metrics)


def replay_joint(logs: Sequence[SLAMLog], params: SLAMParams, rpe_delta_m: float = 1.0,
                 odometry_poses: Sequence[np.ndarray | None] | None = None,
                 standard_metrics: bool = True) -> dict[str, list[dict[str, Any]]]:
    """The run documents of the smoother on the logs of one recording's robots, in
    ``params``' correspondence mode: :func:`acslam_gym.slam.smoother.smooth_recording`
    over all of them, one document each, in order, for :data:`JOINT_SMOOTHER` (the joint
    solve) and for :data:`SMOOTHER` (each log alone, the solve the joint starts from: the
    same as :func:`replay_one` gives), keyed by estimator name."""
    from .smoother import smooth_recording

    odometry = list(odometry_poses) if odometry_poses is not None else [None] * len(logs)
    if len(odometry) != len(logs):
        raise ValueError(f"odometry_poses: one per log ({len(logs)}), got {len(odometry)}")
    alone, joint = smooth_recording(logs, params)
    return {name: [_smoother_document(name, log, params, result, rpe_delta_m, odo,
                                      standard_metrics)
                   for log, result, odo in zip(logs, results, odometry, strict=True)]
            for name, results in ((SMOOTHER, alone), (JOINT_SMOOTHER, joint))}


def _smoother_document(name: str, log: SLAMLog, params: SLAMParams,
                       result: SmootherResult,
                       rpe_delta_m: float, odometry_poses: np.ndarray | None,
                       standard_metrics: bool) -> dict[str, Any]:
    """The run document of a smoother's ``result`` on ``log`` (the fields of a filter's,
    the particle fields None, ``trajectory`` and ``mean_trajectory`` both the smoothed
    path)."""
    report = run_report(log, result.times, result.poses, result.landmarks, odometry_poses,
                        rpe_delta_m, standard_metrics)
    trajectory = np.column_stack([result.times, result.poses]).tolist()
    particles = {"particles": None, "m_min": None, "m_max": None, "mean_particles": None}
    extra = {"smoother_nodes": result.n_nodes, "smoother_iterations": result.iterations,
             "observations_left_out": int((result.association < 0).sum()),
             "odometry_scale": result.odometry_scale.tolist(),
             "smoother_hypothesis": result.hypothesis,
             "smoother_hypothesis_scores": result.hypothesis_scores.tolist(),
             "smoother_loop_closures": result.loop_closures,
             "smoother_frame_turn": result.frame_turn.tolist() or None,
             "smoother_score": None if math.isnan(result.score) else result.score}
    return _document(name, particles, log, params, log.n_steps, result.runtime_s, report,
                     trajectory, trajectory, extra)


SUMMARY_KEYS = ("rmse_m", "rmse_over_odometry", "mean_position_error_m", "ape_rmse_m",
                "ape_aligned_rmse_m", "alignment_rotation_deg", "rpe_trans_rmse_m",
                "rpe_rot_rmse_deg", "estimated_landmarks", "landmark_ratio",
                "hungarian_mean_m", "nearest_match_m", "ms_per_step", "mean_particles")


#: The summary keys that get a 95 % confidence interval over the seeds.
CI_KEYS = ("rmse_m", "rmse_over_odometry", "landmark_ratio")


def summarise(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (dataset, robot, filter): mean of :data:`SUMMARY_KEYS` over the seeds,
    with the sample sd and the Student-t 95 % interval over the seeds of :data:`CI_KEYS`
    (``KEY_sd``, ``KEY_ci95`` clipped at 0: None with one seed). With more than one robot
    of a dataset also one row per (dataset, filter) with ``robot`` ``"all"``: the mean over
    the robots of their means, its interval over the robots (the seeds of one log are not
    independent draws of the log, so the robots are the replicates); with more than one
    dataset also one row per filter with dataset and robot ``"all"``, over every log. The
    pooled rows carry ``rmse_over_odometry_detectable``: the smallest shift of their mean
    the logs could detect (80 % power, :func:`acslam_gym.stats.detectable_difference`)."""
    groups: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["dataset"], r["robot"], r["filter"]), []).append(r)
    rows = []
    for (dataset, robot, name), runs in groups.items():
        row: dict[str, Any] = {"dataset": dataset, "robot": robot, "filter": name,
                               "runs": len(runs),
                               "true_landmarks": runs[0].get("true_landmarks"),
                               "odometry_rmse_m": runs[0].get("odometry_rmse_m")}
        _fill_means(row, runs)
        rows.append(row)
    pooled: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        pooled.setdefault((row["dataset"], row["filter"]), []).append(row)
        if len({r["dataset"] for r in records}) > 1:
            pooled.setdefault(("all", row["filter"]), []).append(row)
    for (dataset, name), per_log in pooled.items():
        if len(per_log) < 2:
            continue
        row = {"dataset": dataset, "robot": "all", "filter": name,
               "runs": sum(r["runs"] for r in per_log), "logs": len(per_log),
               "true_landmarks": per_log[0]["true_landmarks"], "odometry_rmse_m": None}
        _fill_means(row, per_log)
        sd = row.get("rmse_over_odometry_sd")
        row["rmse_over_odometry_detectable"] = (
            None if sd is None else detectable_difference(sd, len(per_log)))
        rows.append(row)
    return rows


def _fill_means(row: dict[str, Any], runs: list[dict[str, Any]]) -> None:
    """``row[key]``: the mean over ``runs`` of each summary key (``None`` where no run has
    it), with the standard deviation and 95 % interval (clipped at 0) of the CI keys."""
    from acslam_gym.stats import mean_ci

    for key in SUMMARY_KEYS:
        vals = [r[key] for r in runs if r.get(key) is not None]
        row[key] = float(np.mean(vals)) if vals else None
        if key in CI_KEYS:
            ci = mean_ci(vals, lo=0.0)
            row[key + "_sd"], row[key + "_ci95"] = ci["std"], ci["ci95"]


def _f(x: Any, nd: int) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def _ci(row: dict[str, Any], key: str, nd: int) -> str:
    ci = row.get(key + "_ci95")
    text = _f(row.get(key), nd)
    return text if not ci else f"{text} [{ci[0]:.{nd}f}, {ci[1]:.{nd}f}]"


def results_markdown(rows: list[dict[str, Any]]) -> str:
    """The results table (one line per dataset, robot and filter; mean [95 % CI] over the
    seeds, or over the robots in the rows of robot "all")."""
    lines = ["| dataset | robot | filter | runs | RMSE (m) | / odometry | mean err (m) | "
             "APE RMSE (m) | aligned (m / deg) | RPE (m / deg) | landmarks est / true | "
             "map err (m) | ms/step |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['dataset']} | {r['robot']} | {r['filter']} | {r['runs']} | "
            f"{_f(r['rmse_m'], 3)} | {_ci(r, 'rmse_over_odometry', 2)} | "
            f"{_f(r['mean_position_error_m'], 3)} | {_f(r['ape_rmse_m'], 3)} | "
            f"{_f(r['ape_aligned_rmse_m'], 3)} / {_f(r['alignment_rotation_deg'], 1)} | "
            f"{_f(r['rpe_trans_rmse_m'], 3)} / {_f(r['rpe_rot_rmse_deg'], 2)} | "
            f"{_f(r['estimated_landmarks'], 1)} / {r['true_landmarks'] or '-'} | "
            f"{_f(r['hungarian_mean_m'], 3)} | {_f(r['ms_per_step'], 3)} |")
    pooled = [r for r in rows if r.get("rmse_over_odometry_detectable") is not None]
    if pooled:
        lines += ["", "Rows of robot all: mean over the logs' means (95 % CI over the logs); "
                  "the smallest shift of that mean of RMSE / odometry the logs could detect "
                  "(80 % power, 5 % level): " + ", ".join(
                      f"{r['dataset']} {r['filter']} {r['rmse_over_odometry_detectable']:.2f}"
                      f" ({r['logs']} logs)" for r in pooled) + "."]
    return "\n".join(lines) + "\n"


def replay(fmt: str, dataset_dir: str | Path, filter_name: str, *, robot: int = 1,
           seed: int = 0, particles: int | None = None, max_steps: int | None = None,
           dt: float = DEFAULT_DT, known_correspondence: bool = False,
           measurement_noise: Sequence[float] | None = None,
           motion_noise: Sequence[float] | None = None, unknown_barcodes: str = "error",
           rpe_delta_m: float = 1.0) -> dict[str, Any]:
    """Load the log of robot ``robot`` in ``dataset_dir`` (``fmt``: ``"mrclam"`` or
    ``"npz"``), run ``filter_name`` over it once; the run document (module docstring)."""
    dataset_dir = Path(dataset_dir)
    log, params = load_log(fmt, dataset_dir, robot, dt, max_steps, unknown_barcodes)
    params = configure(params, particles=particles, known_correspondence=known_correspondence,
                       measurement_noise=measurement_noise, motion_noise=motion_noise)
    doc = replay_one(log, params, filter_name, seed, rpe_delta_m)
    doc.update(format=fmt, dataset=str(dataset_dir), robot=robot, seed=seed)
    return doc
