"""``acslam replay``: run one filter over a recorded log and write its trajectory as JSON.

Usage::

    python -m acslam_gym.slam.replay --format mrclam|npz --dataset-dir DIR --robot N \\
        --algorithm NAME --out OUT.json [--seed S] [--particles N] [--max-steps N]

``--format mrclam`` reads the UTIAS MRCLAM text files of robot N from DIR
(:mod:`.mrclam`). ``--format npz`` reads a :class:`~acslam_gym.slam.log.SLAMLog` file:
``--dataset-dir`` is either the ``.npz`` itself or a directory holding ``RobotN.npz`` (or
``robotN.npz``, or exactly one ``.npz``).

The JSON output has ``trajectory`` (rows ``[time, x, y, theta]`` of the best particle,
pose 0 included), ``mean_trajectory`` (the weighted mean), ``rmse_m`` (position RMSE of
``trajectory`` against the ground truth interpolated at the same times, ``null`` without
ground truth), ``rmse_cm``, the algorithm, the particle settings and the mean population,
the step count, runtime and the parameters used. Printing happens only in this CLI entry.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from .filters import FILTERS, make_filter
from .log import SLAMLog, run_filter_on_log
from .mrclam import DEFAULT_DT, load_mrclam_log
from .params import SLAMParams


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="acslam replay",
        description="Replay a recorded log (MRCLAM or .npz SLAM log) through one filter.",
    )
    parser.add_argument("--format", choices=("mrclam", "npz"), required=True)
    parser.add_argument("--dataset-dir", required=True, type=Path,
                        help="MRCLAM directory, or a .npz log / directory of RobotN.npz")
    parser.add_argument("--robot", type=int, default=1, help="robot number (default 1)")
    parser.add_argument("--algorithm", required=True,
                        help=f"one of {', '.join(sorted(FILTERS))}")
    parser.add_argument("--out", required=True, type=Path, help="output JSON file")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--particles", type=int, default=None,
                        help="particles of the fixed-size filters (ACSLAM: initial population)")
    parser.add_argument("--max-steps", type=int, default=None, help="stop after N steps")
    parser.add_argument("--dt", type=float, default=DEFAULT_DT,
                        help=f"MRCLAM step length in s (default {DEFAULT_DT})")
    parser.add_argument("--known-correspondence", action="store_true",
                        help="use the landmark ids of the log instead of ML association")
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


def load_log(fmt: str, dataset_dir: Path, robot: int, dt: float = DEFAULT_DT,
             max_steps: int | None = None) -> tuple[SLAMLog, SLAMParams]:
    """The log to replay and the parameter preset that suits its source."""
    if fmt == "mrclam":
        return load_mrclam_log(dataset_dir, robot, dt=dt, max_steps=max_steps), \
            SLAMParams.mrclam()
    log = SLAMLog.load(_find_npz(dataset_dir, robot))
    if max_steps is not None:
        log = log.truncated(max_steps)
    return log, SLAMParams.paper()


def replay(args: argparse.Namespace) -> dict[str, Any]:
    """Run the replay described by parsed ``args``; returns the JSON document."""
    log, params = load_log(args.format, args.dataset_dir, args.robot, args.dt, args.max_steps)
    overrides: dict[str, Any] = {"known_correspondence": bool(args.known_correspondence)}
    if args.particles is not None:
        overrides["n_particles"] = int(args.particles)
    params = replace(params, **overrides)
    filt = make_filter(args.algorithm, params)
    result = run_filter_on_log(filt, log, rng=np.random.default_rng(args.seed))
    rmse = result.rmse(log.true_poses)
    trajectory = np.column_stack([result.times, result.best])
    mean_trajectory = np.column_stack([result.times, result.mean])
    steps = int(result.step_seconds.shape[0])
    return {
        "algorithm": filt.name,
        "format": args.format,
        "dataset": str(args.dataset_dir),
        "robot": args.robot,
        "seed": args.seed,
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
        "n_landmarks": int(result.landmarks.shape[0]),
        "trajectory": trajectory.tolist(),
        "mean_trajectory": mean_trajectory.tolist(),
        "params": {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                   for k, v in asdict(params).items()},
    }


def replay_main(argv: Sequence[str] | None = None) -> int:
    """CLI entry: parse ``argv``, replay, write ``--out``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        doc = replay(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"acslam replay: error: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc))
    rmse = "n/a" if doc["rmse_m"] is None else f"{doc['rmse_m']:.4f} m"
    print(f"{doc['algorithm']}: {doc['n_steps']} steps, {doc['ms_per_step']:.3f} ms/step, "
          f"mean particles {doc['mean_particles']:.1f}, RMSE {rmse} -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(replay_main(sys.argv[1:]))
