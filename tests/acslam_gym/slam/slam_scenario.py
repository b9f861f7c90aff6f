"""A tiny pure-numpy SLAM scenario for the tests: a 5 m x 5 m square of landmarks, a robot
driving loops around it, range-bearing observations within 1.10 m and 180 degrees."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acslam_gym.angles import wrap_angle

MAX_RANGE = 1.10
HALF_FOV = np.pi / 2
CLEARANCE = 0.2


@dataclass
class Scenario:
    landmarks: np.ndarray  # (L, 2)
    true_poses: np.ndarray  # (T + 1, 3)
    true_odometry: np.ndarray  # (T, 3)
    odometry: np.ndarray  # (T, 3) noisy
    ranges: list[np.ndarray]
    bearings: list[np.ndarray]
    ids: list[np.ndarray]

    @property
    def n_steps(self) -> int:
        return self.odometry.shape[0]


def grid_landmarks(spacing: float = 0.7, jitter: float = 0.08, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ticks = np.arange(0.35, 5.0, spacing)
    xx, yy = np.meshgrid(ticks, ticks)
    pts = np.stack([xx.ravel(), yy.ravel()], axis=1)
    return pts + rng.uniform(-jitter, jitter, pts.shape)


def scattered_landmarks(n: int = 70, min_sep: float = 0.4, seed: int = 7) -> np.ndarray:
    """Up to ``n`` landmarks in the 5 m x 5 m square, at least ``min_sep`` apart."""
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    for cand in rng.uniform(0.2, 4.8, (40 * n, 2)):
        if all(np.hypot(*(cand - p)) >= min_sep for p in pts):
            pts.append(cand)
            if len(pts) == n:
                break
    return np.array(pts)


def loop_controls(loops: int = 2, step: float = 0.05, radius: float = 0.5) -> np.ndarray:
    """(v*dt, omega*dt) per step for a rounded square loop (side 3 m) run ``loops`` times."""
    straight = int(round((3.0 - 2 * radius) / step))
    turn = int(round(0.5 * np.pi * radius / step))
    one_side = [(step, 0.0)] * straight + [(step, 0.5 * np.pi / turn)] * turn
    return np.array(one_side * 4 * loops, dtype=np.float64)


def integrate(pose: np.ndarray, ds: float, dth: float) -> np.ndarray:
    """Exact unicycle arc of length ds turning by dth, as a robot-frame increment."""
    if abs(dth) < 1e-12:
        return np.array([ds, 0.0, 0.0])
    r = ds / dth
    return np.array([r * np.sin(dth), r * (1.0 - np.cos(dth)), dth])


def compose(pose: np.ndarray, inc: np.ndarray) -> np.ndarray:
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([pose[0] + c * inc[0] - s * inc[1], pose[1] + s * inc[0] + c * inc[1],
                     wrap_angle(pose[2] + inc[2])])


def observe(pose: np.ndarray, landmarks: np.ndarray):
    d = landmarks - pose[:2]
    r = np.hypot(d[:, 0], d[:, 1])
    b = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
    seen = (r <= MAX_RANGE) & (np.abs(b) <= HALF_FOV)
    return r[seen], b[seen], np.flatnonzero(seen)


def make_scenario(
    loops: int = 2,
    seed: int = 0,
    odo_var: tuple[float, float, float] = (1e-5, 1e-5, 1.2e-5),
    range_var: float = 1e-5,
    bearing_var: float = np.radians(0.5) ** 2,
    noise: bool = True,
    landmarks: np.ndarray | None = None,
    odo_bias: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Scenario:
    """A run of ``loops`` laps. ``odo_bias`` is a systematic error added to every odometry
    increment (a mis-calibrated wheel base turns it into a heading drift), on top of the
    zero-mean noise of variance ``odo_var``."""
    rng = np.random.default_rng(seed)
    controls = loop_controls(loops)
    pose = np.array([1.5, 1.0, 0.0])
    poses = [pose]
    true_odo = []
    for ds, dth in controls:
        inc = integrate(pose, ds, dth)
        pose = compose(pose, inc)
        poses.append(pose)
        true_odo.append(inc)
    poses_arr = np.array(poses)
    lms = scattered_landmarks() if landmarks is None else landmarks
    # No landmark on the robot's path (the robot would drive through it).
    gap = np.min(np.hypot(*(lms[:, None, :] - poses_arr[None, :, :2]).transpose(2, 0, 1)),
                 axis=1)
    lms = lms[gap >= CLEARANCE]
    odo, ranges, bearings, ids = [], [], [], []
    for inc, pose in zip(true_odo, poses_arr[1:], strict=True):
        noisy = inc + (rng.standard_normal(3) * np.sqrt(odo_var) if noise else 0.0)
        noisy = noisy + np.asarray(odo_bias)
        odo.append(noisy)
        r, b, i = observe(pose, lms)
        if noise:
            r = r + rng.standard_normal(r.shape) * np.sqrt(range_var)
            b = wrap_angle(b + rng.standard_normal(b.shape) * np.sqrt(bearing_var))
        ranges.append(r)
        bearings.append(np.asarray(b, dtype=np.float64).reshape(-1))
        ids.append(i)
    return Scenario(lms, poses_arr, np.array(true_odo), np.array(odo), ranges, bearings, ids)


def dead_reckoning(scn: Scenario) -> np.ndarray:
    pose = scn.true_poses[0]
    out = [pose]
    for inc in scn.odometry:
        pose = compose(pose, inc)
        out.append(pose)
    return np.array(out)


def run(filt, scn: Scenario, known: bool = False, estimate: str = "best") -> np.ndarray:
    """Run a filter over the scenario; returns the (T + 1, 3) estimated trajectory."""
    out = [filt.best_pose() if estimate == "best" else filt.mean_pose()]
    for t in range(scn.n_steps):
        filt.step(scn.odometry[t], scn.ranges[t], scn.bearings[t],
                  scn.ids[t] if known else None)
        out.append(filt.best_pose() if estimate == "best" else filt.mean_pose())
    return np.array(out)


def position_errors(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.hypot(est[:, 0] - truth[:, 0], est[:, 1] - truth[:, 1])
