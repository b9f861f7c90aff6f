"""The differential-drive robot (Pioneer 3-DX defaults) and its wheel-encoder odometry."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .angles import wrap_angle


@dataclass(frozen=True)
class RobotParams:
    """Pioneer 3-DX defaults (PROTOCOLS.md: radius 250 mm, track about 330-357 mm).

    Attributes:
        radius: collision radius (m).
        track: distance between the wheels (m); converts (v, omega) to wheel speeds.
        wheel_radius: wheel radius (m), for reporting wheel angular rates.
        v_max: forward speed limit (m/s); the action's first component scales it.
        omega_max: turn-rate limit (rad/s); the action's second component scales it.
        mass: body mass (kg), used by the physics for contacts.
    """

    radius: float = 0.25
    track: float = 0.33
    wheel_radius: float = 0.09
    v_max: float = 0.4
    omega_max: float = 1.5
    mass: float = 9.0

    def __post_init__(self) -> None:
        for name in ("radius", "track", "wheel_radius", "v_max", "omega_max", "mass"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"RobotParams.{name} must be a positive number, got {v!r}")

    def wheel_speeds(self, v: float, omega: float) -> tuple[float, float]:
        """(left, right) wheel rim speeds (m/s) for a body twist (v, omega)."""
        half = 0.5 * self.track * omega
        return v - half, v + half

    def twist(self, left: float, right: float) -> tuple[float, float]:
        """Body twist (v, omega) for (left, right) wheel rim speeds (m/s)."""
        return 0.5 * (left + right), (right - left) / self.track


@dataclass(frozen=True)
class OdometryParams:
    """Wheel-encoder odometry noise: variance 0.1 px^2 = 1e-5 m^2 per component
    (docs/paper-reading.md#units-and-scale).

    Attributes:
        var_dx, var_dy: variance (m^2) of zero-mean Gaussian noise added to each component of
            the translational increment (robot frame) every step.
        var_dtheta: variance (rad^2) of the noise on the heading increment; the paper gives
            none, our documented default is 1.2e-5 rad^2 (0.2 deg standard deviation).
        wheel_slip: when the body is blocked by a contact, the wheels slip: the encoders report
            the actual motion plus this fraction of (commanded - actual) wheel motion.
    """

    var_dx: float = 1e-5
    var_dy: float = 1e-5
    var_dtheta: float = 1.2e-5
    wheel_slip: float = 0.5

    def __post_init__(self) -> None:
        for name in ("var_dx", "var_dy", "var_dtheta", "wheel_slip"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"OdometryParams.{name} must be >= 0, got {v!r}")
        if self.wheel_slip > 1:
            raise ValueError(f"OdometryParams.wheel_slip must be in [0, 1], got {self.wheel_slip}")

    @classmethod
    def noiseless(cls) -> OdometryParams:
        """Exact odometry (Case II of the paper has no noise)."""
        return cls(0.0, 0.0, 0.0, 0.0)

    @property
    def is_noiseless(self) -> bool:
        return self.var_dx == 0 and self.var_dy == 0 and self.var_dtheta == 0

    @property
    def std(self) -> NDArray[np.float64]:
        return np.sqrt([self.var_dx, self.var_dy, self.var_dtheta])


def compose_increment(increment: NDArray[np.float64], ds: float, dtheta: float) -> None:
    """Append a sub-step (forward distance ``ds`` along the current heading, then a turn of
    ``dtheta``) to a running body-frame increment ``(dx, dy, dtheta)``, in place."""
    th = increment[2]
    increment[0] += ds * np.cos(th)
    increment[1] += ds * np.sin(th)
    increment[2] = th + dtheta


def apply_increment(
    pose: NDArray[np.float64], increment: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Pose after a body-frame increment (Eq. 3 without noise; docs/developer/conventions.md)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array(
        [
            pose[0] + c * increment[0] - s * increment[1],
            pose[1] + s * increment[0] + c * increment[1],
            wrap_angle(pose[2] + increment[2]),
        ]
    )


def relative_increment(
    pose0: NDArray[np.float64], pose1: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The body-frame increment that takes ``pose0`` to ``pose1`` (inverse of apply)."""
    c, s = np.cos(pose0[2]), np.sin(pose0[2])
    dx, dy = pose1[0] - pose0[0], pose1[1] - pose0[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose1[2] - pose0[2])])
