"""A recorded-log format, so all four filters run on identical inputs.

A :class:`SLAMLog` holds T steps. Step t (0-based) is: apply odometry increment
``odometry[t]`` (dx, dy, dtheta in the robot frame at the previous pose,
docs/developer/conventions.md), then process the observations whose ``obs_step`` is t.
Poses are indexed 0..T: pose 0 is the start, pose t+1 the pose after step t.

**File layout** (one ``.npz``, written with :func:`numpy.savez_compressed`, read with
``allow_pickle=False``):

=====================  =============  ===================================================
key                    shape / dtype  meaning
=====================  =============  ===================================================
``format``             () str         ``"acslam-slam-log"``
``version``            () int         :data:`LOG_FORMAT_VERSION`
``dt``                 () float       nominal step length (s)
``times``              (T+1,) float   time stamp of each pose (s)
``odometry``           (T, 3) float   odometry increments per step
``obs_step``           (N,) int       step of each observation, non-decreasing
``obs_range``          (N,) float     range (m)
``obs_bearing``        (N,) float     bearing (rad, robot frame, CCW, 0 ahead)
``obs_id``             (N,) int       optional: landmark id of each observation
``controls``           (T, 2) float   optional: (v m/s, omega rad/s) commanded per step
``true_poses``         (T+1, 3)       optional: ground-truth poses
``true_landmarks``     (L, 2) float   optional: ground-truth landmark positions
``true_landmark_ids``  (L,) int       optional: their ids
``metadata_json``      () str         JSON object (source, units, free-form notes)
=====================  =============  ===================================================

Observations are stored flat (one row per observation) with their step index, which keeps
the file rectangular however many landmarks each step sees.
"""

from __future__ import annotations

import json
import math
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .filters import SLAMFilter
from .types import FloatArray, IntArray

LOG_FORMAT = "acslam-slam-log"
LOG_FORMAT_VERSION = 1

_OPTIONAL = ("obs_id", "controls", "true_poses", "true_landmarks", "true_landmark_ids")


def _float_array(name: str, value: ArrayLike, shape: tuple[int | None, ...]) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    text = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape,
                                                                              strict=True)):
        raise ValueError(f"{name} must have shape {text}, got shape {arr.shape}")
    return arr


def _int_array(name: str, value: ArrayLike, length: int | None = None) -> IntArray:
    arr = np.asarray(value)
    if arr.ndim != 1 or (length is not None and arr.shape[0] != length):
        want = "(N,)" if length is None else f"({length},)"
        raise ValueError(f"{name} must have shape {want}, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not (np.isfinite(arr).all() and (arr == np.round(arr)).all()):
            raise ValueError(f"{name} must hold integers, got dtype {arr.dtype}")
    return arr.astype(np.int64)


def _flatten(arrays: list[ArrayLike]) -> np.ndarray:
    if not arrays:
        return np.zeros(0)
    return np.concatenate([np.ravel(a) for a in arrays])


def _head(a: np.ndarray | None, k: int) -> np.ndarray | None:
    return None if a is None else a[:k]


def odometry_from_controls(controls: ArrayLike, dt: float) -> FloatArray:
    """Robot-frame increments (T, 3) of unicycle commands (v, omega) held for ``dt`` each.

    Exact arc integration: ``dx = v/w sin(w dt)``, ``dy = v/w (1 - cos(w dt))``,
    ``dtheta = w dt`` (the straight line limit when ``w dt`` is tiny).
    """
    u = _float_array("controls", controls, (None, 2))
    return _arc_increments(u[:, 0] * dt, u[:, 1] * dt)


def _arc_increments(ds: FloatArray, dth: FloatArray) -> FloatArray:
    small = np.abs(dth) < 1e-9
    safe = np.where(small, 1.0, dth)
    sinc = np.where(small, 1.0 - dth * dth / 6.0, np.sin(safe) / safe)
    cosc = np.where(small, 0.5 * dth, (1.0 - np.cos(safe)) / safe)
    return np.stack([ds * sinc, ds * cosc, dth], axis=-1)


@dataclass
class SLAMLog:
    """A recorded run: odometry per step, observations, optional ground truth.

    See the module docstring for the meaning and shape of every field. ``odometry`` may be
    None when ``controls`` (v, omega per step) are given: the increments are then their exact
    unicycle arcs over ``dt`` (:func:`odometry_from_controls`).
    """

    odometry: FloatArray | None
    obs_step: IntArray
    obs_range: FloatArray
    obs_bearing: FloatArray
    obs_id: IntArray | None = None
    dt: float = 0.1
    times: FloatArray | None = None
    controls: FloatArray | None = None
    true_poses: FloatArray | None = None
    true_landmarks: FloatArray | None = None
    true_landmark_ids: IntArray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.odometry is None:
            if self.controls is None:
                raise ValueError("a SLAM log needs odometry (T, 3) or controls (T, 2)")
            self.odometry = odometry_from_controls(self.controls, self.dt)
        self.odometry = _float_array("odometry", self.odometry, (None, 3))
        t = self.odometry.shape[0]
        self.obs_step = _int_array("obs_step", self.obs_step)
        n = self.obs_step.shape[0]
        self.obs_range = _float_array("obs_range", self.obs_range, (n,))
        self.obs_bearing = _float_array("obs_bearing", self.obs_bearing, (n,))
        if self.obs_id is not None:
            self.obs_id = _int_array("obs_id", self.obs_id, n)
        if n and (self.obs_step.min() < 0 or self.obs_step.max() >= t):
            raise ValueError(f"obs_step must lie in [0, {t}), got values in "
                             f"[{self.obs_step.min()}, {self.obs_step.max()}]")
        if n and (np.diff(self.obs_step) < 0).any():
            raise ValueError("obs_step must be non-decreasing (observations in step order)")
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ValueError(f"dt must be finite and > 0, got {self.dt!r}")
        self.dt = float(self.dt)
        if self.times is None:
            self.times = np.arange(t + 1) * self.dt
        self.times = _float_array("times", self.times, (t + 1,))
        if self.controls is not None:
            self.controls = _float_array("controls", self.controls, (t, 2))
        if self.true_poses is not None:
            self.true_poses = _float_array("true_poses", self.true_poses, (t + 1, 3))
        if self.true_landmarks is not None:
            self.true_landmarks = _float_array("true_landmarks", self.true_landmarks, (None, 2))
        if self.true_landmark_ids is not None:
            length = None if self.true_landmarks is None else self.true_landmarks.shape[0]
            self.true_landmark_ids = _int_array("true_landmark_ids", self.true_landmark_ids,
                                                length)
        for name in ("odometry", "obs_range", "obs_bearing", "times"):
            if not np.isfinite(getattr(self, name)).all():
                raise ValueError(f"{name} must be finite")
        self._offsets = np.searchsorted(self.obs_step, np.arange(t + 1), side="left")

    # -- construction ----------------------------------------------------------------------

    @classmethod
    def from_steps(
        cls,
        odometry: ArrayLike,
        ranges: list[ArrayLike],
        bearings: list[ArrayLike],
        ids: list[ArrayLike] | None = None,
        **kwargs: Any,
    ) -> SLAMLog:
        """Build a log from per-step lists of observation arrays."""
        odo = np.asarray(odometry, dtype=np.float64)
        if len(ranges) != odo.shape[0] or len(bearings) != odo.shape[0]:
            raise ValueError(
                f"ranges and bearings need one entry per step ({odo.shape[0]}), got "
                f"{len(ranges)} and {len(bearings)}"
            )
        counts = [np.size(r) for r in ranges]
        step = np.repeat(np.arange(len(ranges)), counts)
        obs_id = None if ids is None else _flatten(ids).astype(np.int64)
        return cls(odo, step, _flatten(ranges), _flatten(bearings), obs_id, **kwargs)

    # -- access ------------------------------------------------------------------------

    @property
    def n_steps(self) -> int:
        return int(self.odometry.shape[0])

    @property
    def n_observations(self) -> int:
        return int(self.obs_step.shape[0])

    def initial_pose(self) -> FloatArray:
        """Ground-truth pose 0 if known, else the origin."""
        if self.true_poses is not None:
            return self.true_poses[0].copy()
        return np.zeros(3)

    @property
    def offsets(self) -> IntArray:
        """(T + 1,): the observations of step t are rows ``offsets[t]..offsets[t + 1]``."""
        return self._offsets

    def observations(self, t: int) -> tuple[FloatArray, FloatArray, IntArray | None]:
        """(ranges, bearings, ids or None) of step t."""
        a, b = self._offsets[t], self._offsets[t + 1]
        ids = None if self.obs_id is None else self.obs_id[a:b]
        return self.obs_range[a:b], self.obs_bearing[a:b], ids

    def truncated(self, max_steps: int) -> SLAMLog:
        """The first ``max_steps`` steps."""
        t = min(int(max_steps), self.n_steps)
        n = int(self._offsets[t])
        return SLAMLog(
            self.odometry[:t], self.obs_step[:n], self.obs_range[:n], self.obs_bearing[:n],
            _head(self.obs_id, n), self.dt, self.times[: t + 1], _head(self.controls, t),
            _head(self.true_poses, t + 1), self.true_landmarks, self.true_landmark_ids,
            dict(self.metadata),
        )

    # -- files ---------------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write the log as one ``.npz`` (layout in the module docstring)."""
        path = Path(path)
        arrays: dict[str, np.ndarray] = {
            "format": np.array(LOG_FORMAT),
            "version": np.array(LOG_FORMAT_VERSION),
            "dt": np.array(self.dt),
            "times": self.times,
            "odometry": self.odometry,
            "obs_step": self.obs_step,
            "obs_range": self.obs_range,
            "obs_bearing": self.obs_bearing,
            "metadata_json": np.array(json.dumps(self.metadata)),
        }
        for name in _OPTIONAL:
            value = getattr(self, name)
            if value is not None:
                arrays[name] = value
        with path.open("wb") as fh:
            np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SLAMLog:
        """Read a log written by :meth:`save`; ValueError naming the file if it is broken."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {key: data[key] for key in data.files}
        except FileNotFoundError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise ValueError(f"{path}: not a readable SLAM log .npz ({exc})") from exc
        if str(arrays.get("format", "")) != LOG_FORMAT:
            raise ValueError(f"{path}: not a SLAM log (missing or wrong 'format' entry)")
        version = int(arrays.get("version", -1))
        if version != LOG_FORMAT_VERSION:
            raise ValueError(f"{path}: unsupported SLAM log version {version}, "
                             f"expected {LOG_FORMAT_VERSION}")
        required = ("dt", "times", "odometry", "obs_step", "obs_range", "obs_bearing")
        missing = [key for key in required if key not in arrays]
        if missing:
            raise ValueError(f"{path}: SLAM log is missing {missing}")
        try:
            metadata = json.loads(str(arrays.get("metadata_json", "{}")))
            return cls(
                arrays["odometry"], arrays["obs_step"], arrays["obs_range"],
                arrays["obs_bearing"], arrays.get("obs_id"), float(arrays["dt"]),
                arrays["times"], arrays.get("controls"), arrays.get("true_poses"),
                arrays.get("true_landmarks"), arrays.get("true_landmark_ids"), metadata,
            )
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: broken SLAM log: {exc}") from exc


@dataclass
class RunResult:
    """What :func:`run_filter_on_log` returns. Index t of a trajectory is pose t."""

    algorithm: str
    times: FloatArray  # (T + 1,)
    best: FloatArray  # (T + 1, 3) best-particle pose
    mean: FloatArray  # (T + 1, 3) weighted mean pose
    n_particles: IntArray  # (T,) population after each step
    ess: FloatArray  # (T,) ESS of each step's weights (before resampling)
    step_seconds: FloatArray  # (T,) wall time per step (see run_filter_on_log)
    landmarks: FloatArray  # (K, 2) final map of the best particle
    landmark_covariances: FloatArray  # (K, 2, 2)
    cpu_s: float = math.nan  # CPU time of the filter's work (s), the process's

    @property
    def runtime_s(self) -> float:
        return float(self.step_seconds.sum())

    def rmse(self, truth: FloatArray | None, estimate: str = "best") -> float | None:
        """Position RMSE (m) of the ``"best"`` or ``"mean"`` trajectory against truth."""
        if truth is None:
            return None
        est = self.best if estimate == "best" else self.mean
        return position_rmse(est, truth)


def position_rmse(estimate: ArrayLike, truth: ArrayLike) -> float:
    """Root-mean-square position error (m) between two (T, >=2) trajectories."""
    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(truth, dtype=np.float64)
    if est.shape[0] != ref.shape[0]:
        raise ValueError(f"trajectories differ in length: {est.shape[0]} vs {ref.shape[0]}")
    d = est[:, :2] - ref[:, :2]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def run_filter_on_log(
    filt: SLAMFilter,
    log: SLAMLog,
    *,
    max_steps: int | None = None,
    reset: bool = True,
    rng: np.random.Generator | None = None,
    stepwise: bool = False,
) -> RunResult:
    """Run ``filt`` over ``log`` (from the log's initial pose when ``reset``).

    By default the whole log is filtered in one compiled call
    (:meth:`~acslam_gym.slam.filters.SLAMFilter.filter_log`) and ``step_seconds`` is the
    call's wall time shared evenly among the steps; ``stepwise=True`` calls
    :meth:`~acslam_gym.slam.filters.SLAMFilter.step` once per step and times each step.
    Both give the same particles, bit for bit."""
    if reset:
        filt.reset(log.initial_pose(), rng)
    known = filt.params.known_correspondence
    if known and log.obs_id is None:
        raise ValueError("the filter uses known correspondence but the log has no obs_id")
    t_total = log.n_steps if max_steps is None else min(int(max_steps), log.n_steps)
    best = np.empty((t_total + 1, 3))
    mean = np.empty((t_total + 1, 3))
    n_particles = np.empty(t_total, dtype=np.int64)
    ess = np.empty(t_total)
    seconds = np.empty(t_total)
    best[0], mean[0] = filt.best_pose(), filt.mean_pose()
    clock = time.perf_counter
    cpu = 0.0
    if stepwise:
        for t in range(t_total):
            ranges, bearings, ids = log.observations(t)
            start, cpu_start = clock(), time.process_time()
            filt.step(log.odometry[t], ranges, bearings, ids if known else None)
            seconds[t] = clock() - start
            cpu += time.process_time() - cpu_start
            best[t + 1] = filt.best_pose()
            mean[t + 1] = filt.mean_pose()
            n_particles[t] = filt.n_particles
            ess[t] = filt.ess
    else:
        offsets = log.offsets[: t_total + 1]
        n_obs = int(offsets[-1])
        start, cpu_start = clock(), time.process_time()
        filt.filter_log(log.odometry[:t_total], offsets, log.obs_range[:n_obs],
                        log.obs_bearing[:n_obs], log.obs_id[:n_obs] if known else None,
                        best, mean, n_particles, ess)
        seconds[:] = (clock() - start) / max(t_total, 1)
        cpu = time.process_time() - cpu_start
    lm, lm_cov = filt.landmark_map()
    return RunResult(filt.name, log.times[: t_total + 1].copy(), best, mean, n_particles, ess,
                     seconds, lm, lm_cov, cpu)
