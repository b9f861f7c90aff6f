"""Loader for the UTIAS Multi-Robot Cooperative Localization and Mapping (MRCLAM) dataset.

A dataset directory holds whitespace-separated text files, each starting with four ``#``
header lines:

* ``RobotN_Odometry.dat``: ``time v omega`` (commanded forward / angular velocity),
* ``RobotN_Measurement.dat``: ``time barcode range bearing``,
* ``RobotN_Groundtruth.dat``: ``time x y theta``,
* ``Landmark_Groundtruth.dat``: ``id x y sd_x sd_y``,
* ``Barcodes.dat``: ``id barcode`` (subjects 1-5 are the robots, 6-20 the landmarks).

Conversion to a :class:`~acslam_gym.slam.log.SLAMLog` (:func:`mrclam_to_log`):

* **Time grid.** Steps of fixed length ``dt`` (default 0.02 s, the odometry rate of the
  dataset) from ``t0`` = the later of the first odometry and first ground-truth time stamp,
  up to the earlier of their last stamps.
* **Odometry.** Each odometry row's ``(v, omega)`` is held until the next row. Over a step
  the held commands are integrated exactly (unicycle arcs, split at command changes) and
  composed into one robot-frame increment (docs/developer/conventions.md).
* **Measurements.** Barcodes are mapped to subject ids through ``Barcodes.dat``; rows whose
  subject is a robot are dropped (and counted), the rest become observations of landmark
  ``id`` = subject. A barcode missing from ``Barcodes.dat`` is an error unless the
  caller asks to drop such rows (``unknown_barcodes="drop"``). A measurement with time
  stamp in ``[t0 + k dt, t0 + (k+1) dt)`` belongs to step k and is processed after that
  step's odometry (latency below ``dt``).
* **Ground truth.** Poses at the step boundaries are interpolated linearly (heading
  unwrapped first); the initial pose of a run is ground-truth pose 0.

**Bad input.** Every table is checked as it is read (:func:`read_table`): a row that is not
the expected count of numbers, a NaN or infinite value, a time stamp earlier than the row
before it, a file without data rows, a non-positive range and an unknown barcode each raise
a one-line ``ValueError`` that names the file and its line number.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from acslam_gym.angles import wrap_angle

from .log import SLAMLog, _arc_increments
from .types import FloatArray

ROBOT_IDS = frozenset(range(1, 6))
DEFAULT_DT = 0.02


def _data_line_numbers(path: Path) -> list[int]:
    """1-based line numbers of the data rows of ``path`` (``#`` and blank lines skipped)."""
    with path.open() as fh:
        return [k for k, line in enumerate(fh, 1)
                if line.strip() and not line.lstrip().startswith("#")]


def _bad_row(path: Path, row: int, what: str) -> ValueError:
    """A one-line error naming the file, the line of data row ``row`` and the problem."""
    line = _data_line_numbers(path)[row]
    return ValueError(f"{path}: line {line}: {what}")


def read_table(path: Path, n_cols: int, *, time_column: bool = True,
               allow_empty: bool = False) -> FloatArray:
    """Rows of a MRCLAM ``.dat`` file (``#`` lines skipped) as an (N, n_cols) array.

    Raises a one-line ValueError naming the file and the line for a row that is not
    ``n_cols`` numbers, a NaN or infinite value, a time (column 0, when ``time_column``) that
    is earlier than the row before it, and for a file without data rows (unless
    ``allow_empty``).
    """
    if not path.is_file():
        raise FileNotFoundError(f"MRCLAM file not found: {path}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            data = np.loadtxt(path, comments="#", ndmin=2, dtype=np.float64)
    except ValueError:
        data = None
    if data is None or (data.size and data.shape[1] != n_cols):
        with path.open() as fh:
            for k, line in enumerate(fh, 1):
                fields = line.split("#", 1)[0].split()
                if not fields:
                    continue
                try:
                    [float(f) for f in fields]
                except ValueError:
                    raise ValueError(f"{path}: line {k}: expected {n_cols} numbers, got "
                                     f"{line.strip()!r}") from None
                if len(fields) != n_cols:
                    raise ValueError(f"{path}: line {k}: expected {n_cols} columns, got "
                                     f"{len(fields)} ({line.strip()!r})")
        raise ValueError(f"{path}: not a MRCLAM table of {n_cols} numeric columns")
    if data.size == 0:
        if not allow_empty:
            raise ValueError(f"{path}: no data rows (expected {n_cols} columns per row)")
        return np.zeros((0, n_cols))
    finite = np.isfinite(data).all(axis=1)
    if not finite.all():
        row = int(np.flatnonzero(~finite)[0])
        raise _bad_row(path, row, f"non-finite value in {data[row].tolist()}")
    if time_column and data.shape[0] > 1:
        back = np.flatnonzero(np.diff(data[:, 0]) < 0.0)
        if back.size:
            row = int(back[0]) + 1
            now, before = float(data[row, 0]), float(data[row - 1, 0])
            raise _bad_row(path, row, f"time {now!r} s is earlier than the row before it "
                                      f"({before!r} s); times must not decrease")
    return data


@dataclass
class MRCLAMData:
    """The raw tables of one robot (times in s, SI units)."""

    robot: int
    odometry: FloatArray  # (N, 3) time, v, omega
    measurements: FloatArray  # (N, 4) time, subject id, range, bearing (landmarks only)
    groundtruth: FloatArray | None  # (N, 4) time, x, y, theta
    landmarks: FloatArray | None  # (L, 5) id, x, y, sd_x, sd_y
    dropped_robot_measurements: int = 0
    dropped_unknown_barcodes: int = 0


def load_mrclam(dataset_dir: str | Path, robot: int,
                unknown_barcodes: str = "error") -> MRCLAMData:
    """Read the files of robot ``robot`` (1-5) from ``dataset_dir``.

    A measurement whose barcode is not in ``Barcodes.dat`` raises a ValueError naming the
    file and the line (``unknown_barcodes="error"``, the default) or is dropped and counted
    (``"drop"``). Measurements of the other robots are always dropped and counted.
    """
    if unknown_barcodes not in ("error", "drop"):
        raise ValueError(f"unknown_barcodes must be 'error' or 'drop', got {unknown_barcodes!r}")
    root = Path(dataset_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"MRCLAM dataset directory not found: {root}")
    if isinstance(robot, bool) or robot not in ROBOT_IDS:
        raise ValueError(f"robot must be one of 1-5, got {robot!r}")
    odometry = read_table(root / f"Robot{robot}_Odometry.dat", 3)
    meas_path = root / f"Robot{robot}_Measurement.dat"
    raw = read_table(meas_path, 4)
    barcodes = read_table(root / "Barcodes.dat", 2, time_column=False)
    gt_path = root / f"Robot{robot}_Groundtruth.dat"
    groundtruth = read_table(gt_path, 4) if gt_path.is_file() else None
    lm_path = root / "Landmark_Groundtruth.dat"
    landmarks = read_table(lm_path, 5, time_column=False) if lm_path.is_file() else None

    bad_range = raw[:, 2] <= 0.0
    if bad_range.any():
        row = int(np.flatnonzero(bad_range)[0])
        raise _bad_row(meas_path, row, f"range {float(raw[row, 2])!r} m must be > 0")
    subject_of = {int(b): int(s) for s, b in barcodes}
    subjects = np.array([subject_of.get(int(b), -1) for b in raw[:, 1]], dtype=np.int64)
    unknown = subjects < 0
    if unknown.any() and unknown_barcodes == "error":
        row = int(np.flatnonzero(unknown)[0])
        raise _bad_row(meas_path, row, f"barcode {int(raw[row, 1])} is not in "
                                       f"{root / 'Barcodes.dat'} ({int(unknown.sum())} such "
                                       f"rows; unknown_barcodes='drop' / "
                                       f"--drop-unknown-barcodes skips them)")
    if landmarks is not None:
        is_landmark = np.isin(subjects, landmarks[:, 0].astype(np.int64))
    else:
        is_landmark = subjects > max(ROBOT_IDS)
    is_robot = np.isin(subjects, list(ROBOT_IDS))
    keep = is_landmark & ~unknown
    measurements = raw[keep].copy()
    measurements[:, 1] = subjects[keep]
    return MRCLAMData(robot, odometry, measurements, groundtruth, landmarks,
                      int(is_robot.sum()), int(unknown.sum()))


def integrate_odometry(odometry: FloatArray, t0: float, dt: float, n_steps: int) -> FloatArray:
    """Robot-frame increments (n_steps, 3) of held (v, omega) commands over the steps
    ``[t0 + k dt, t0 + (k+1) dt)``."""
    edges = t0 + dt * np.arange(n_steps + 1)
    t_cmd = odometry[:, 0]
    inside = t_cmd[(t_cmd > edges[0]) & (t_cmd < edges[-1])]
    bounds = np.union1d(edges, inside)
    start, stop = bounds[:-1], bounds[1:]
    cmd = np.searchsorted(t_cmd, start, side="right") - 1
    v = np.where(cmd >= 0, odometry[np.maximum(cmd, 0), 1], 0.0)
    w = np.where(cmd >= 0, odometry[np.maximum(cmd, 0), 2], 0.0)
    tau = stop - start
    sub = _arc_increments(v * tau, w * tau)
    # Compose the sub-increments of each step in that step's starting frame.
    step = np.minimum(np.searchsorted(edges, start, side="right") - 1, n_steps - 1)
    first = np.searchsorted(step, np.arange(n_steps), side="left")
    cum = np.cumsum(sub[:, 2])
    before = np.concatenate([[0.0], cum])[:-1]  # heading turned before each sub-interval
    phi = before - before[first][step]
    c, s = np.cos(phi), np.sin(phi)
    dx = c * sub[:, 0] - s * sub[:, 1]
    dy = s * sub[:, 0] + c * sub[:, 1]
    out = np.empty((n_steps, 3))
    out[:, 0] = np.add.reduceat(dx, first)
    out[:, 1] = np.add.reduceat(dy, first)
    out[:, 2] = np.add.reduceat(sub[:, 2], first)
    return out


def interpolate_poses(groundtruth: FloatArray, times: FloatArray) -> FloatArray:
    """Ground-truth poses (T, 3) at ``times`` (linear; heading unwrapped, then wrapped)."""
    t = groundtruth[:, 0]
    x = np.interp(times, t, groundtruth[:, 1])
    y = np.interp(times, t, groundtruth[:, 2])
    th = wrap_angle(np.interp(times, t, np.unwrap(groundtruth[:, 3])))
    return np.stack([x, y, th], axis=-1)


def mrclam_to_log(data: MRCLAMData, dt: float = DEFAULT_DT,
                  max_steps: int | None = None) -> SLAMLog:
    """Convert one robot's tables to a :class:`SLAMLog` (see the module docstring)."""
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0, got {dt!r}")
    if data.odometry.shape[0] == 0:
        raise ValueError(f"robot {data.robot}: no odometry rows")
    t0, t1 = float(data.odometry[0, 0]), float(data.odometry[-1, 0])
    if data.groundtruth is not None and data.groundtruth.shape[0]:
        t0 = max(t0, float(data.groundtruth[0, 0]))
        t1 = min(t1, float(data.groundtruth[-1, 0]))
    n_steps = int(np.floor((t1 - t0) / dt + 1e-9))
    if max_steps is not None:
        n_steps = min(n_steps, int(max_steps))
    if n_steps < 1:
        raise ValueError(f"robot {data.robot}: the odometry and ground truth overlap for "
                         f"less than one step of {dt} s")
    times = t0 + dt * np.arange(n_steps + 1)
    odometry = integrate_odometry(data.odometry, t0, dt, n_steps)
    meas = data.measurements
    step = np.floor((meas[:, 0] - t0) / dt).astype(np.int64)
    keep = (step >= 0) & (step < n_steps)
    meas, step = meas[keep], step[keep]
    true_poses = None
    if data.groundtruth is not None and data.groundtruth.shape[0]:
        true_poses = interpolate_poses(data.groundtruth, times)
    lm_xy = lm_ids = None
    if data.landmarks is not None:
        lm_xy, lm_ids = data.landmarks[:, 1:3], data.landmarks[:, 0].astype(np.int64)
    metadata = {
        "source": "mrclam",
        "robot": data.robot,
        "dt": dt,
        "t0": t0,
        "dropped_robot_measurements": data.dropped_robot_measurements,
        "dropped_unknown_barcodes": data.dropped_unknown_barcodes,
    }
    return SLAMLog(odometry, step, meas[:, 2], wrap_angle(meas[:, 3]).reshape(-1),
                   meas[:, 1].astype(np.int64), dt, times, None, true_poses, lm_xy, lm_ids,
                   metadata)


def load_mrclam_log(dataset_dir: str | Path, robot: int, dt: float = DEFAULT_DT,
                    max_steps: int | None = None, unknown_barcodes: str = "error") -> SLAMLog:
    """:func:`load_mrclam` then :func:`mrclam_to_log`."""
    log = mrclam_to_log(load_mrclam(dataset_dir, robot, unknown_barcodes=unknown_barcodes),
                        dt=dt, max_steps=max_steps)
    log.metadata["dataset_dir"] = str(dataset_dir)
    return log
