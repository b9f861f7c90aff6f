"""``acslam replay``: run filters over recorded logs, with standard metrics and a results table.

Usage::

    acslam replay --format mrclam|npz --dataset-dir DIR [DIR ...] (--robot N [N ...] |
        --all-robots) --filter NAME [NAME ...] --out FOLDER [--seeds K] [--seed S]
        [--particles N] [--max-steps N] [--dt S] [--known-correspondence]
        [--measurement-noise RANGE_SD BEARING_SD] [--motion-noise SD_X SD_Y SD_THETA]
        [--drop-unknown-barcodes] [--rpe-delta M]
    acslam replay --estimate-noise --format ... --dataset-dir DIR --robot N [--out FOLDER]

``--format mrclam`` reads the UTIAS MRCLAM text files of each robot from each DIR
(:mod:`.mrclam`); ``--all-robots`` takes every robot 1-5 whose files are there.
``--format npz`` reads a :class:`~acslam_gym.slam.log.SLAMLog` file: DIR is either the
``.npz`` itself or a directory holding ``RobotN.npz`` (or ``robotN.npz``, or exactly one
``.npz``).

Parameters: :meth:`SLAMParams.mrclam` for MRCLAM logs, :meth:`SLAMParams.paper` for ``.npz``
logs, then ``--particles``, ``--measurement-noise`` (range and bearing sd, m and rad; the
new-landmark threshold keeps its Mahalanobis distance) and ``--motion-noise`` (sd per step of
the log of the odometry increment's x, y and heading: m, m, rad).

``--estimate-noise`` fits both noise models to each log's ground truth
(:func:`acslam_gym.slam.noise.estimate_noise`), prints them with the options that set them,
writes ``noise.json`` to ``--out`` if given, and runs no filter.

Each filter runs on each log with ``--seeds`` generators (``numpy.random.default_rng([S,
k])`` for seed index k). Written to ``--out`` as the runs finish: per run
``<dataset>_robot<N>_<filter>_seed<k>.json`` (best-particle ``trajectory`` rows ``[t, x, y,
theta]``, ``mean_trajectory``, the metrics of :func:`acslam_gym.slam.evaluation.run_report`:
position RMSE, the paper's mean position error, APE / RPE from evo, RMSE over odometry-only,
estimated / true landmark count and map error, runtime and parameters) and its TUM
trajectory ``.tum``; per log the ground truth and dead reckoning as TUM files; ``results.json``
(every run record without trajectories, and the summary) and ``results.md`` (one table row
per dataset, robot and filter; mean over the seeds). Printing happens only in this CLI entry.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from .evaluation import dead_reckoning, run_report, write_tum
from .filters import FILTERS, make_filter
from .log import SLAMLog, run_filter_on_log
from .mrclam import DEFAULT_DT, ROBOT_IDS, load_mrclam_log
from .noise import estimate_noise, with_noise
from .params import SLAMParams


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def _number(text: str, strict: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0.0 or (strict and value == 0.0):
        raise argparse.ArgumentTypeError(
            f"expected a finite number {'>' if strict else '>='} 0, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    return _number(text, strict=True)


def _nonnegative_float(text: str) -> float:
    return _number(text, strict=False)


def _filter_name(text: str) -> str:
    if text not in FILTERS:
        raise argparse.ArgumentTypeError(f"unknown filter {text!r}; expected one of "
                                         f"{', '.join(sorted(FILTERS))}")
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="acslam replay",
        description="Replay recorded logs (MRCLAM or .npz SLAM logs) through SLAM filters.",
    )
    parser.add_argument("--format", choices=("mrclam", "npz"), required=True)
    parser.add_argument("--dataset-dir", required=True, type=Path, nargs="+",
                        help="MRCLAM directories, or .npz logs / directories of RobotN.npz")
    robots = parser.add_mutually_exclusive_group()
    robots.add_argument("--robot", type=int, nargs="+", default=[1],
                        choices=sorted(ROBOT_IDS), help="robot numbers (default 1)")
    robots.add_argument("--all-robots", action="store_true",
                        help="every robot 1-5 whose files the dataset holds")
    parser.add_argument("--filter", type=_filter_name, nargs="+", default=None,
                        help=f"filters to run: {', '.join(sorted(FILTERS))}")
    parser.add_argument("--out", type=Path, default=None, help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="base random seed (default 0)")
    parser.add_argument("--seeds", type=_positive_int, default=1,
                        help="filter seeds per log (default 1)")
    parser.add_argument("--particles", type=_positive_int, default=None,
                        help="particles of the fixed-size filters (ACSLAM: initial population)")
    parser.add_argument("--max-steps", type=_positive_int, default=None,
                        help="stop after N steps")
    parser.add_argument("--dt", type=_positive_float, default=DEFAULT_DT,
                        help=f"MRCLAM step length in s (default {DEFAULT_DT})")
    parser.add_argument("--known-correspondence", action="store_true",
                        help="use the landmark ids of the log instead of ML association")
    parser.add_argument("--measurement-noise", type=_positive_float, nargs=2, default=None,
                        metavar=("RANGE_SD", "BEARING_SD"),
                        help="the filters' measurement noise sds (m, rad)")
    parser.add_argument("--motion-noise", type=_nonnegative_float, nargs=3, default=None,
                        metavar=("SD_X", "SD_Y", "SD_THETA"),
                        help="odometry increment noise sds per step (m, m, rad)")
    parser.add_argument("--estimate-noise", action="store_true",
                        help="fit the noise models to the ground truth, print them, run no "
                             "filter")
    parser.add_argument("--drop-unknown-barcodes", action="store_true",
                        help="MRCLAM: skip measurements whose barcode is not in Barcodes.dat "
                             "(default: an error naming the row)")
    parser.add_argument("--rpe-delta", type=_positive_float, default=1.0, metavar="M",
                        help="travel (m) between the pose pairs of the RPE (default 1)")
    return parser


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


def configure(params: SLAMParams, args: argparse.Namespace) -> SLAMParams:
    """``params`` with the command line's particle count, correspondence and noise models."""
    overrides: dict[str, Any] = {"known_correspondence": bool(args.known_correspondence)}
    if args.particles is not None:
        overrides["n_particles"] = int(args.particles)
    params = replace(params, **overrides)
    if args.measurement_noise is not None:
        params = with_noise(params, *args.measurement_noise)
    if args.motion_noise is not None:
        params = with_noise(params, motion_sd=tuple(args.motion_noise))
    return params


def _jsonable_params(params: SLAMParams) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in asdict(params).items()}


def replay_one(log: SLAMLog, params: SLAMParams, name: str, seed: Sequence[int] | int,
               rpe_delta_m: float = 1.0, odometry_poses: np.ndarray | None = None
               ) -> dict[str, Any]:
    """Run filter ``name`` once over ``log``; the run document (trajectories and metrics)."""
    filt = make_filter(name, params)
    result = run_filter_on_log(filt, log, rng=np.random.default_rng(seed))
    steps = int(result.step_seconds.shape[0])
    report = run_report(log, result.times, result.best, result.landmarks, odometry_poses,
                        rpe_delta_m)
    rmse = report.get("position_rmse_m")
    return {
        "filter": filt.name,
        "particles": params.n_particles,
        "m_min": params.m_min,
        "m_max": params.m_max,
        "mean_particles": float(result.n_particles.mean()) if steps else float(filt.n_particles),
        "known_correspondence": params.known_correspondence,
        "n_steps": steps,
        "dt": log.dt,
        "runtime_s": result.runtime_s,
        "ms_per_step": 1e3 * result.runtime_s / steps if steps else 0.0,
        "rmse_m": rmse,
        "rmse_cm": None if rmse is None else 100.0 * rmse,
        **report,
        "trajectory": np.column_stack([result.times, result.best]).tolist(),
        "mean_trajectory": np.column_stack([result.times, result.mean]).tolist(),
        "params": _jsonable_params(params),
    }


SUMMARY_KEYS = ("rmse_m", "rmse_over_odometry", "mean_position_error_m", "ape_rmse_m",
                "rpe_trans_rmse_m", "rpe_rot_rmse_deg", "estimated_landmarks",
                "landmark_ratio", "hungarian_mean_m", "nearest_match_m", "ms_per_step",
                "mean_particles")


def summarise(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (dataset, robot, filter): mean of :data:`SUMMARY_KEYS` over the seeds."""
    groups: dict[tuple[str, int, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["dataset"], r["robot"], r["filter"]), []).append(r)
    rows = []
    for (dataset, robot, name), runs in groups.items():
        row: dict[str, Any] = {"dataset": dataset, "robot": robot, "filter": name,
                               "runs": len(runs),
                               "true_landmarks": runs[0].get("true_landmarks"),
                               "odometry_rmse_m": runs[0].get("odometry_rmse_m")}
        for key in SUMMARY_KEYS:
            vals = [r[key] for r in runs if r.get(key) is not None]
            row[key] = float(np.mean(vals)) if vals else None
            if key in ("rmse_m", "rmse_over_odometry") and len(vals) > 1:
                row[key + "_sd"] = float(np.std(vals, ddof=1))
        rows.append(row)
    return rows


def _f(x: Any, nd: int) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def results_markdown(rows: list[dict[str, Any]]) -> str:
    """The results table (one line per dataset, robot and filter)."""
    lines = ["| dataset | robot | filter | runs | RMSE (m) | / odometry | mean err (m) | "
             "APE RMSE (m) | RPE (m / deg) | landmarks est / true | map err (m) | ms/step |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['dataset']} | {r['robot']} | {r['filter']} | {r['runs']} | "
            f"{_f(r['rmse_m'], 3)} | {_f(r['rmse_over_odometry'], 2)} | "
            f"{_f(r['mean_position_error_m'], 3)} | {_f(r['ape_rmse_m'], 3)} | "
            f"{_f(r['rpe_trans_rmse_m'], 3)} / {_f(r['rpe_rot_rmse_deg'], 2)} | "
            f"{_f(r['estimated_landmarks'], 1)} / {r['true_landmarks'] or '-'} | "
            f"{_f(r['hungarian_mean_m'], 3)} | {_f(r['ms_per_step'], 3)} |")
    return "\n".join(lines) + "\n"


def _dataset_name(path: Path) -> str:
    return path.stem if path.suffix == ".npz" else path.resolve().name


def _write(path: Path, doc: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))


def run(args: argparse.Namespace, report: Any = None) -> dict[str, Any]:
    """Run every (dataset, robot, filter, seed) of parsed ``args``; write files to
    ``args.out`` as each run finishes; ``report(record)`` is called after each run."""
    out: Path = args.out
    unknown = "drop" if args.drop_unknown_barcodes else "error"
    records: list[dict[str, Any]] = []
    doc: dict[str, Any] = {"command": "acslam replay " + " ".join(args.argv),
                           "runs": records, "summary": []}
    for dataset_dir in args.dataset_dir:
        robots = (available_robots(args.format, dataset_dir) if args.all_robots
                  else args.robot)
        name = _dataset_name(dataset_dir)
        for robot in robots:
            log, base = load_log(args.format, dataset_dir, robot, args.dt, args.max_steps,
                                 unknown)
            params = configure(base, args)
            stem = f"{name}_robot{robot}"
            odo = dead_reckoning(log)
            if log.true_poses is not None:
                write_tum(out / f"{stem}_groundtruth.tum", log.times, log.true_poses)
            write_tum(out / f"{stem}_odometry.tum", log.times, odo)
            for filt in args.filter:
                for k in range(args.seeds):
                    run_doc = replay_one(log, params, filt, [args.seed, k], args.rpe_delta,
                                         odo)
                    run_doc.update(dataset=name, dataset_dir=str(dataset_dir), robot=robot,
                                   format=args.format, seed=[args.seed, k])
                    key = f"{stem}_{filt}_seed{k}"
                    traj = np.array(run_doc["trajectory"])
                    write_tum(out / f"{key}.tum", traj[:, 0], traj[:, 1:])
                    _write(out / f"{key}.json", run_doc)
                    record = {k2: v for k2, v in run_doc.items()
                              if k2 not in ("trajectory", "mean_trajectory")}
                    records.append(record)
                    doc["summary"] = summarise(records)
                    _write(out / "results.json", doc)
                    (out / "results.md").write_text(results_markdown(doc["summary"]))
                    if report is not None:
                        report(record)
    return doc


def noise_estimates(args: argparse.Namespace) -> list[tuple[str, int, Any]]:
    """(dataset, robot, :class:`~acslam_gym.slam.noise.NoiseEstimate`) of every log."""
    unknown = "drop" if args.drop_unknown_barcodes else "error"
    out = []
    for dataset_dir in args.dataset_dir:
        robots = (available_robots(args.format, dataset_dir) if args.all_robots
                  else args.robot)
        for robot in robots:
            log, _ = load_log(args.format, dataset_dir, robot, args.dt, args.max_steps, unknown)
            out.append((_dataset_name(dataset_dir), robot, estimate_noise(log)))
    return out


def _print_run(r: dict[str, Any]) -> None:
    ratio = r.get("rmse_over_odometry")
    rmse = "n/a" if r["rmse_m"] is None else f"{r['rmse_m']:.4f} m"
    extra = "" if ratio is None else f" ({ratio:.2f} x odometry)"
    lm = r["estimated_landmarks"]
    true = r.get("true_landmarks")
    print(f"{r['dataset']} robot {r['robot']} {r['filter']} seed {r['seed'][1]}: "
          f"{r['n_steps']} steps, {r['ms_per_step']:.3f} ms/step, mean particles "
          f"{r['mean_particles']:.1f}, RMSE {rmse}{extra}, landmarks {lm}"
          f"{'' if true is None else f' / {true}'}", flush=True)


def replay_main(argv: Sequence[str] | None = None) -> int:
    """CLI entry: parse ``argv``, replay, write ``--out``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = argv
    if not args.estimate_noise:
        if args.filter is None:
            parser.error("--filter is required (unless --estimate-noise)")
        if args.out is None:
            parser.error("--out is required (unless --estimate-noise)")
    start = time.perf_counter()
    try:
        if args.estimate_noise:
            estimates = noise_estimates(args)
            for name, robot, est in estimates:
                print(f"{name} robot {robot}:\n{est.summary()}")
            if args.out is not None:
                _write(args.out / "noise.json",
                       {"estimates": [{"dataset": n, "robot": r, **e.to_dict()}
                                      for n, r, e in estimates]})
            return 0
        doc = run(args, report=_print_run)
    except (ValueError, FileNotFoundError) as exc:
        print(f"acslam replay: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"acslam replay: interrupted; the finished runs are in {args.out}",
              file=sys.stderr)
        return 130
    print(results_markdown(doc["summary"]), end="")
    print(f"{len(doc['runs'])} runs in {time.perf_counter() - start:.1f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(replay_main(sys.argv[1:]))
