"""Run one SLAM filter over a recorded log and write its trajectory as JSON.

    acslam replay --format mrclam|npz --dataset-dir DIR --robot N --filter NAME \\
        --out DIR [--seed S] [--particles N] [--max-steps N]

``--format mrclam`` reads the UTIAS MRCLAM text files of robot N from DIR; ``--format
npz`` reads a SLAMLog file (``--dataset-dir`` is the ``.npz`` itself or a folder holding
``RobotN.npz``, ``robotN.npz`` or exactly one ``.npz``). Writes ``replay.json`` to
``--out``: ``trajectory`` (rows ``[time, x, y, theta]`` of the best particle, pose 0
included), ``mean_trajectory``, ``rmse_m`` (position RMSE against the ground truth
interpolated at the same times, ``null`` without ground truth), ``rmse_cm``, the filter,
the particle settings and the mean population, the step count, the runtime, the
parameters, the command and the machine (:func:`acslam_gym.slam.replay.replay`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, machine_info, out_dir, write_json
from acslam_gym.scripts._run import command


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("replay")


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("replay", argv)
    return command("replay", lambda: run(args), args.out)


def run(args: argparse.Namespace) -> int:
    """Replay; write ``replay.json``; print one line. A log that cannot be read is a usage
    error (status 2) and writes nothing."""
    from acslam_gym.slam.mrclam import DEFAULT_DT
    from acslam_gym.slam.replay import replay

    try:
        doc = replay(args.format, args.dataset_dir, args.filter, robot=args.robot,
                     seed=args.seed, particles=args.particles, max_steps=args.max_steps,
                     dt=DEFAULT_DT if args.dt is None else args.dt,
                     known_correspondence=args.known_correspondence)
    except (ValueError, FileNotFoundError) as exc:
        print(f"acslam replay: error: {exc}", file=sys.stderr)
        return 2
    doc["command"] = command_line()
    doc["machine"] = machine_info()
    path = write_json(out_dir(args.out) / "replay.json", doc)
    rmse = "n/a" if doc["rmse_m"] is None else f"{doc['rmse_m']:.4f} m"
    print(f"{doc['algorithm']}: {doc['n_steps']} steps, {doc['ms_per_step']:.3f} ms/step, "
          f"mean particles {doc['mean_particles']:.1f}, RMSE {rmse} -> {Path(path)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
