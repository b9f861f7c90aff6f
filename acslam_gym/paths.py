"""Path smoothness of a driven trajectory: total absolute heading change and path length.

A smooth explorer turns little per metre driven. ``heading_change_per_m`` is the sum of
``|wrap(theta[t+1] - theta[t])|`` over the trajectory divided by the distance driven: a
straight run gives 0, a wiggle along a wall adds both its left and its right turns. Turns
on the spot (e.g. the explorer's look-around, ``initial_turn``) count as heading change
without distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .angles import wrap_angle


@dataclass(frozen=True)
class PathSmoothness:
    """``heading_change_rad`` (total absolute), ``length_m`` and their ratio (rad/m; NaN
    when the robot did not move)."""

    heading_change_rad: float
    length_m: float

    @property
    def heading_change_per_m(self) -> float:
        return self.heading_change_rad / self.length_m if self.length_m > 0 else float("nan")


def path_smoothness(poses: ArrayLike) -> PathSmoothness:
    """Smoothness of a trajectory of (T, 3) poses ``(x, y, theta)`` (m, m, rad)."""
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"poses must have shape (T, 3), got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("poses must be finite")
    if p.shape[0] < 2:
        return PathSmoothness(0.0, 0.0)
    dtheta = np.abs(np.asarray(wrap_angle(np.diff(p[:, 2]))))
    step = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))
    return PathSmoothness(float(dtheta.sum()), float(step.sum()))
