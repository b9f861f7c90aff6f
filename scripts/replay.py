"""Replay recorded logs through SLAM filters: trajectories, standard metrics, a results table.

    acslam replay --format mrclam|npz --dataset-dir DIR [DIR ...] \\
        [--robot N | --robots 1,2 | --all-robots] (--filter NAME | --filters a,b) \\
        --out DIR [--seed S] [--seeds K] [--particles N] [--population MIN MAX] \\
        [--max-steps N] [--dt S] [--summary-only] \\
        [--known-correspondence] [--measurement-noise RANGE_SD BEARING_SD] \\
        [--motion-noise SD_X SD_Y SD_THETA] [--turn-rate-noise SD TIME_CONSTANT] \\
        [--drop-unknown-barcodes] [--rpe-delta M]
    acslam replay --estimate-noise --format ... --dataset-dir DIR [--robot N] [--out DIR]

``--format mrclam`` reads the UTIAS MRCLAM text files of each robot from each DIR;
``--all-robots`` takes every robot 1-5 whose files are there. ``--format npz`` reads a
SLAMLog file (DIR is the ``.npz`` itself or a folder holding ``RobotN.npz``, ``robotN.npz``
or exactly one ``.npz``). Parameters: the MRCLAM preset for MRCLAM logs, the paper preset
for ``.npz`` logs; ``--measurement-noise`` (range and bearing sd, m and rad) and
``--motion-noise`` (sd per step of the odometry increment's x, y and heading: m, m, rad)
set the filters' noise models (:mod:`acslam_gym.slam.replay`); ``--motion-noise`` is a white
model and also turns the smoother's turn-rate error process off, which
``--turn-rate-noise SD TIME_CONSTANT`` (rad/s, s; after ``--motion-noise``) sets.

``--estimate-noise`` fits both noise models to each log's ground truth
(:func:`acslam_gym.slam.noise.estimate_noise`), prints them with the options that set them,
writes ``noise.json`` to ``--out`` and runs no filter.

Each filter runs on each log with the seeds ``--seed`` .. ``--seed + --seeds - 1``;
``smoother`` (:mod:`acslam_gym.slam.smoother`: the maximum a posteriori path and map under
the same models, by batch least squares, with the same correspondence mode) draws no random
numbers and runs once per log, as seed ``--seed``. ``smoother-joint`` solves every robot
given of a dataset at once, over one map (:func:`acslam_gym.slam.smoother.smooth_logs`;
with ``--known-correspondence`` the robots share the landmarks by id; without, a robot's
map turned against the others' is turned onto them first), and writes one run per robot;
with both, ``smoother``'s runs are the solves alone the joint one starts from (each log
smoothed once). Written
to ``--out`` as the runs finish: ``runs/<dataset>_robot<N>_<filter>_seed<S>.json`` (the run
document: best-particle ``trajectory`` rows ``[t, x, y, theta]``, ``mean_trajectory``,
position RMSE, the paper's mean position error, APE / RPE from evo, the RMSE over
odometry-only dead reckoning, estimated / true landmark count and map error, runtime,
parameters), ``tum/<same name>.tum`` (the trajectory in TUM format, which ``evo_ape tum``
reads) and ``tum/<dataset>_robot<N>_groundtruth.tum`` / ``..._odometry.tum``;
``results.json`` (every run without its trajectories, the summary, the command and the
machine) and ``results.md`` (one row per dataset, robot and filter: the mean over the
seeds). With a single run, ``replay.json`` holds its run document too.
``--summary-only`` writes results.json and results.md alone (no run documents, no TUM
files) and leaves out evo's APE / RPE: for sweeps of hundreds of runs, whose run documents
hold 30,000-pose trajectories. ``--population MIN MAX`` sets ACSLAM's population range
(with ``--particles``, its initial population). A log that cannot be
read is a usage error (status 2) naming the file and the line, and writes nothing.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, machine_info, out_dir, write_json
from acslam_gym.scripts._run import RunWriter, command


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("replay")


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("replay", argv)
    return command("replay", lambda: run(args), args.out)


def _logs(args: argparse.Namespace) -> list[tuple[str, int, Any, Any]]:
    """(dataset name, robot, log, preset parameters) of every log the options name."""
    from acslam_gym.slam.mrclam import DEFAULT_DT
    from acslam_gym.slam.replay import available_robots, load_log

    unknown = "drop" if args.drop_unknown_barcodes else "error"
    dt = DEFAULT_DT if args.dt is None else args.dt
    out = []
    for dataset_dir in args.dataset_dir:
        dataset_dir = Path(dataset_dir)
        if args.all_robots:
            robots = available_robots(args.format, dataset_dir)
        else:
            robots = args.robots or [args.robot]
        name = dataset_dir.stem if dataset_dir.suffix == ".npz" else dataset_dir.resolve().name
        for robot in robots:
            log, params = load_log(args.format, dataset_dir, robot, dt, args.max_steps, unknown)
            out.append((name, robot, log, params))
    return out


def _print_run(r: dict[str, Any]) -> None:
    ratio = r.get("rmse_over_odometry")
    rmse = "n/a" if r["rmse_m"] is None else f"{r['rmse_m']:.4f} m"
    extra = "" if ratio is None else f" ({ratio:.2f} x odometry)"
    true = r.get("true_landmarks")
    particles = ("" if r["mean_particles"] is None
                 else f", mean particles {r['mean_particles']:.1f}")
    print(f"{r['dataset']} robot {r['robot']} {r['filter']} seed {r['seed']}: "
          f"{r['n_steps']} steps, {r['ms_per_step']:.3f} ms/step{particles}, "
          f"RMSE {rmse}{extra}, landmarks "
          f"{r['estimated_landmarks']}{'' if true is None else f' / {true}'}", flush=True)


def estimate(args: argparse.Namespace) -> int:
    """``--estimate-noise``: print the fitted noise of every log; write ``noise.json``."""
    from acslam_gym.slam.noise import estimate_noise

    try:
        estimates = [(name, robot, estimate_noise(log)) for name, robot, log, _ in _logs(args)]
    except (ValueError, FileNotFoundError) as exc:
        print(f"acslam replay: error: {exc}", file=sys.stderr)
        return 2
    for name, robot, est in estimates:
        print(f"{name} robot {robot}:\n{est.summary()}")
    write_json(out_dir(args.out) / "noise.json",
               {"command": command_line(), "machine": machine_info(),
                "estimates": [{"dataset": n, "robot": r, **e.to_dict()}
                              for n, r, e in estimates]})
    return 0


def run(args: argparse.Namespace) -> int:
    """Replay every (log, filter, seed); write the files as each run finishes."""
    if args.estimate_noise:
        return estimate(args)
    from acslam_gym.slam.evaluation import dead_reckoning, write_tum
    from acslam_gym.slam.replay import (
        JOINT_SMOOTHER,
        SMOOTHER,
        configure,
        replay_joint,
        replay_one,
        results_markdown,
        summarise,
    )

    try:
        logs = _logs(args)
        configured = [(name, robot, log,
                       configure(params, particles=args.particles,
                                 known_correspondence=args.known_correspondence,
                                 measurement_noise=args.measurement_noise,
                                 motion_noise=args.motion_noise,
                                 turn_rate_noise=args.turn_rate_noise,
                                 population=args.population))
                      for name, robot, log, params in logs]
    except (ValueError, FileNotFoundError) as exc:
        print(f"acslam replay: error: {exc}", file=sys.stderr)
        return 2
    filters = args.filters or [args.filter]
    seeds = [args.seed + k for k in range(args.seeds)]
    out = out_dir(args.out)
    writer = RunWriter(out)
    records: list[dict[str, Any]] = []
    doc: dict[str, Any] = {"command": command_line(), "machine": machine_info(),
                           "runs": records, "summary": []}
    last: dict[str, Any] = {}
    odometry = {(name, robot): dead_reckoning(log) for name, robot, log, _ in configured}
    # dataset -> estimator -> robot -> run document: the joint smoother solves every robot
    # of a dataset at once, and its solves alone are the smoother's
    joint: dict[str, dict[str, dict[int, dict[str, Any]]]] = {}
    for name, robot, log, params in configured:
        stem = f"{name}_robot{robot}"
        odo = odometry[(name, robot)]
        full = not args.summary_only
        if log.true_poses is not None and full:
            write_tum(out / "tum" / f"{stem}_groundtruth.tum", log.times, log.true_poses)
        if full:
            write_tum(out / "tum" / f"{stem}_odometry.tum", log.times, odo)
        for filt in filters:
            # the smoother draws no random numbers: one run per log, labelled --seed
            for seed in seeds[:1] if filt in (SMOOTHER, JOINT_SMOOTHER) else seeds:
                if filt == JOINT_SMOOTHER or (filt == SMOOTHER and JOINT_SMOOTHER in filters):
                    if name not in joint:  # every robot of the dataset, solved once
                        mine = [(r, lg) for n, r, lg, _ in configured if n == name]
                        docs = replay_joint([lg for _, lg in mine], params, args.rpe_delta,
                                            [odometry[(name, r)] for r, _ in mine], full)
                        joint[name] = {est: {r: d for (r, _), d in
                                             zip(mine, docs[est], strict=True)}
                                       for est in docs}
                    run_doc = joint[name][filt][robot]
                else:
                    run_doc = replay_one(log, params, filt, seed, args.rpe_delta, odo, full)
                run_doc.update(dataset=name, robot=robot, format=args.format, seed=seed,
                               command=doc["command"])
                key = f"{stem}_{filt}_seed{seed}"
                traj = run_doc["trajectory"]
                if full:
                    write_tum(out / "tum" / f"{key}.tum", [row[0] for row in traj],
                              [row[1:] for row in traj])
                    writer.add(key, run_doc)
                record = {k: v for k, v in run_doc.items()
                          if k not in ("trajectory", "mean_trajectory")}
                records.append(record)
                doc["summary"] = summarise(records)
                write_json(out / "results.json", doc)
                (out / "results.md").write_text(results_markdown(doc["summary"]))
                _print_run(record)
                last = run_doc
    if len(records) == 1 and not args.summary_only:
        write_json(out / "replay.json", {**last, "machine": doc["machine"]})
    print(results_markdown(doc["summary"]), end="")
    print(f"{len(records)} runs -> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
