"""Run one filter over a recorded log and return its trajectory (``acslam replay``).

The command line is ``acslam_gym.scripts.replay``. ``fmt="mrclam"`` reads the UTIAS
MRCLAM text files of robot N from DIR (:mod:`.mrclam`). ``fmt="npz"`` reads a
:class:`~acslam_gym.slam.log.SLAMLog` file: ``dataset_dir`` is either the ``.npz`` itself
or a directory holding ``RobotN.npz`` (or ``robotN.npz``, or exactly one ``.npz``).

The returned document has ``trajectory`` (rows ``[time, x, y, theta]`` of the best particle,
pose 0 included), ``mean_trajectory`` (the weighted mean), ``rmse_m`` (position RMSE of
``trajectory`` against the ground truth interpolated at the same times, ``null`` without
ground truth), ``rmse_cm``, the algorithm, the particle settings and the mean population,
the step count, runtime and the parameters used. Printing happens only in this CLI entry.
"""

from __future__ import annotations

import math
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from .filters import make_filter
from .log import SLAMLog, run_filter_on_log
from .mrclam import DEFAULT_DT, load_mrclam_log
from .params import SLAMParams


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


def replay(
    fmt: str,
    dataset_dir: str | Path,
    filter_name: str,
    *,
    robot: int = 1,
    seed: int = 0,
    particles: int | None = None,
    max_steps: int | None = None,
    dt: float = DEFAULT_DT,
    known_correspondence: bool = False,
) -> dict[str, Any]:
    """Run ``filter_name`` over the log of robot ``robot`` in ``dataset_dir`` (``fmt``:
    ``"mrclam"`` or ``"npz"``) with ``numpy.random.default_rng(seed)``; returns the JSON
    document described in the module docstring."""
    dataset_dir = Path(dataset_dir)
    log, params = load_log(fmt, dataset_dir, robot, dt, max_steps)
    overrides: dict[str, Any] = {"known_correspondence": bool(known_correspondence)}
    if particles is not None:
        overrides["n_particles"] = int(particles)
    params = replace(params, **overrides)
    filt = make_filter(filter_name, params)
    result = run_filter_on_log(filt, log, rng=np.random.default_rng(seed))
    rmse = result.rmse(log.true_poses)
    trajectory = np.column_stack([result.times, result.best])
    mean_trajectory = np.column_stack([result.times, result.mean])
    steps = int(result.step_seconds.shape[0])
    return {
        "algorithm": filt.name,
        "format": fmt,
        "dataset": str(dataset_dir),
        "robot": robot,
        "seed": seed,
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
