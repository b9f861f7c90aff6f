"""The "world" the device emulators drive, and a pure-numpy default world (a square room).

The emulators (:mod:`acslam_gym.envs.real.emulators`) never simulate physics themselves; they call
an
object implementing :class:`World`:

* ``step(v, omega, dt)``: advance the robot with forward velocity ``v`` (m/s) and rotational
  velocity ``omega`` (rad/s) for ``dt`` seconds (the world may refuse motion, e.g. at a wall).
* ``pose() -> (x, y, theta)``: true robot pose in the world frame (m, rad in (-pi, pi]).
* ``scan(angles) -> ranges``: ranges (m) from the laser at the robot centre along ``angles``
  (rad, robot frame, 0 ahead, counter-clockwise positive); ``inf`` (or NaN) where nothing is
  hit.
* optional ``stalled() -> bool``: the last step was blocked (sets the SIP stall bits).

The fake Pioneer calls ``step``/``pose``/``scan`` (sonar) from its thread and the fake LMS100
calls ``scan`` from its own; both wrap the world with :func:`locked`, which returns one shared
:class:`LockedWorld` per world object, so calls are serialised. A simulator adapter only has
to implement the three methods.
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from acslam_gym.angles import wrap_angle

__all__ = ["LockedWorld", "SquareRoomWorld", "World", "locked"]


@runtime_checkable
class World(Protocol):
    """What the emulators need from a world (see the module docstring)."""

    def step(self, v: float, omega: float, dt: float) -> None:
        """Move the robot for ``dt`` s with velocities ``v`` (m/s), ``omega`` (rad/s)."""

    def pose(self) -> tuple[float, float, float]:
        """True pose (x, y, theta)."""

    def scan(self, angles: np.ndarray) -> np.ndarray:
        """Ranges (m) along robot-frame ``angles``; inf where nothing is hit."""


class LockedWorld:
    """Serialises every call to a wrapped world with one re-entrant lock."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.lock = threading.RLock()

    def step(self, v: float, omega: float, dt: float) -> None:
        """See :meth:`World.step`."""
        with self.lock:
            self.world.step(v, omega, dt)

    def pose(self) -> tuple[float, float, float]:
        """See :meth:`World.pose`."""
        with self.lock:
            x, y, th = self.world.pose()
        return float(x), float(y), float(th)

    def scan(self, angles: np.ndarray) -> np.ndarray:
        """See :meth:`World.scan`."""
        with self.lock:
            return np.asarray(self.world.scan(np.asarray(angles, dtype=np.float64)),
                              dtype=np.float64)

    def stalled(self) -> bool:
        """The wrapped world's ``stalled()``, or False if it has none."""
        f = getattr(self.world, "stalled", None)
        with self.lock:
            return bool(f()) if callable(f) else False


_LOCKED: weakref.WeakKeyDictionary[object, LockedWorld] = weakref.WeakKeyDictionary()
_LOCKED_GUARD = threading.Lock()


def locked(world: World | LockedWorld) -> LockedWorld:
    """The shared :class:`LockedWorld` of ``world`` (created on first use)."""
    if isinstance(world, LockedWorld):
        return world
    with _LOCKED_GUARD:
        try:
            lw = _LOCKED.get(world)
        except TypeError:  # not weak-referenceable: cannot share, wrap once
            return LockedWorld(world)
        if lw is None:
            lw = LockedWorld(world)
            _LOCKED[world] = lw
        return lw


class SquareRoomWorld:
    """A square room ``[-half_size, half_size]^2`` with optional round pillars.

    The robot is a disc of ``robot_radius``; a step that would overlap a wall or pillar does
    not translate (rotation still applies) and sets :meth:`stalled`. Pure numpy, exact
    unicycle arcs.
    """

    def __init__(self, half_size: float = 4.0, pose: Sequence[float] = (0.0, 0.0, 0.0),
                 robot_radius: float = 0.25,
                 pillars: Sequence[tuple[float, float, float]] = ((2.0, 1.0, 0.3),)) -> None:
        if not half_size > robot_radius:
            raise ValueError(f"half_size must exceed robot_radius, got {half_size}")
        self.half_size = float(half_size)
        self.robot_radius = float(robot_radius)
        self.pillars = np.asarray(pillars, dtype=np.float64).reshape(-1, 3)
        x, y, th = (float(v) for v in pose)
        if self._collides(x, y):
            raise ValueError(f"start pose {tuple(pose)} overlaps a wall or pillar")
        self._pose = [x, y, float(wrap_angle(th))]
        self._stalled = False

    def _collides(self, x: float, y: float) -> bool:
        lim = self.half_size - self.robot_radius
        if abs(x) > lim or abs(y) > lim:
            return True
        if self.pillars.size:
            d = np.hypot(self.pillars[:, 0] - x, self.pillars[:, 1] - y)
            if np.any(d < self.pillars[:, 2] + self.robot_radius):
                return True
        return False

    def step(self, v: float, omega: float, dt: float) -> None:
        """Advance with an exact arc; blocked translations leave the position unchanged."""
        if not dt > 0:
            return
        x, y, th = self._pose
        n = max(1, math.ceil(dt / 0.02))
        h = dt / n
        self._stalled = False
        for _ in range(n):
            dth = omega * h
            if abs(dth) < 1e-9:
                nx, ny = x + v * h * math.cos(th), y + v * h * math.sin(th)
            else:
                r = v / omega
                nx = x + r * (math.sin(th + dth) - math.sin(th))
                ny = y - r * (math.cos(th + dth) - math.cos(th))
            if v != 0.0 and self._collides(nx, ny):
                self._stalled = True
            else:
                x, y = nx, ny
            th = float(wrap_angle(th + dth))
        self._pose = [x, y, th]

    def pose(self) -> tuple[float, float, float]:
        """True pose (x, y, theta)."""
        return (self._pose[0], self._pose[1], self._pose[2])

    def stalled(self) -> bool:
        """True if the last step was blocked."""
        return self._stalled

    def scan(self, angles: np.ndarray) -> np.ndarray:
        """Ray-cast from the robot centre to the walls and pillars."""
        x, y, th = self._pose
        a = th + np.asarray(angles, dtype=np.float64)
        c, s = np.cos(a), np.sin(a)
        h = self.half_size
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(c > 0, (h - x) / c, np.where(c < 0, (-h - x) / c, np.inf))
            ty = np.where(s > 0, (h - y) / s, np.where(s < 0, (-h - y) / s, np.inf))
        t = np.minimum(tx, ty)
        for px, py, pr in self.pillars:
            ox, oy = x - px, y - py
            b = ox * c + oy * s
            disc = b * b - (ox * ox + oy * oy - pr * pr)
            with np.errstate(invalid="ignore"):
                hit = -b - np.sqrt(disc)
            ok = (disc >= 0) & (hit > 0)
            t = np.where(ok & (hit < t), hit, t)
        return t
