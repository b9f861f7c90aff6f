"""A point-robot simulator for the explorer tests: unicycle kinematics and a tiny ray
caster against segments and circles (no pymunk, no SLAM: the explorer gets the true pose
and landmark positions as its "estimate")."""

from __future__ import annotations

import math

import numpy as np

from acslam_gym.angles import wrap_angle


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """The four walls (4, 4) of an axis-aligned rectangle."""
    return np.array([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]], float)


def cast(pose, angles, max_range, walls, circles=None) -> np.ndarray:
    """Ranges of beams from ``pose`` against segments (N, 4) and circles (K, 3)."""
    th = pose[2] + angles
    d = np.column_stack([np.cos(th), np.sin(th)])
    o = np.asarray(pose[:2], float)
    r = np.full(angles.shape, float(max_range))
    p0 = walls[:, :2]
    e = walls[:, 2:] - p0
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    w = (p0 - o)[None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
    ok = (np.abs(den) > 1e-12) & (t >= 0) & (u >= 0) & (u <= 1)
    r = np.minimum(r, np.where(ok, t, np.inf).min(axis=1))
    if circles is not None and len(circles):
        c = circles[:, :2] - o
        b = d @ c.T
        disc = b**2 - (np.sum(c**2, axis=1) - circles[:, 2] ** 2)[None]
        with np.errstate(invalid="ignore"):
            t = b - np.sqrt(disc)
        r = np.minimum(r, np.where((disc >= 0) & (t >= 0), t, np.inf).min(axis=1))
    return r


def simulate(core, pose, walls, angles, max_range, circles=None, steps=3000, dt=0.1,
             record=None):
    """Drive the unicycle ``pose`` with the explorer's commands until done.

    Returns ``(steps run, final pose, last command)``; ``record`` (a list) receives
    ``(k, pose, ranges, command)`` per step.
    """
    pose = np.asarray(pose, float).copy()
    lms = np.zeros((0, 2)) if circles is None else circles[:, :2]
    cmd = None
    for k in range(steps):
        ranges = cast(pose, angles, max_range, walls, circles)
        cmd = core.step(pose, lms, ranges, angles, max_range)
        if record is not None:
            record.append((k, pose.copy(), ranges, cmd))
        if cmd.done:
            return k, pose, cmd
        pose[0] += cmd.v * math.cos(pose[2]) * dt
        pose[1] += cmd.v * math.sin(pose[2]) * dt
        pose[2] = float(wrap_angle(pose[2] + cmd.omega * dt))
    return steps, pose, cmd
