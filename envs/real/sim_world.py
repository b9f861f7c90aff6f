"""A pymunk world for the device emulators: :class:`SimulatorWorld`.

It implements the emulator world protocol of :mod:`acslam_gym.envs.real.world` on top of the
simulator's :class:`acslam_gym.world.World`, so the fake Pioneer integrates its velocity
commands in the same physics as ``ACSLAMSensors-v0`` (walls and landmarks stop the robot; it
slides along walls) and the fake LMS100 scans the same walls and landmarks::

    sim = SimulatorWorld("case1", seed=0)
    with FakePioneer(sim) as robot, FakeLMS100(sim) as laser:
        ...

* ``step(v, omega, dt)``: the fake robot calls this with its own physics period (about
  20 ms, irregular: it is wall-clock time). The time is accumulated and the pymunk world is
  advanced in fixed steps of ``physics_dt`` (default 20 ms, one pymunk substep each); the
  remainder carries over to the next call. More than ``max_catch_up`` s of backlog (the
  process was stalled) is dropped with a debug message rather than simulated in a burst.
  As in the simulator, a new command acts one physics step after it is given.
* ``pose()``: the true pose (x, y, theta), map frame, theta in (-pi, pi].
* ``scan(angles)``: ranges from the robot centre along robot-frame ``angles`` with
  :func:`acslam_gym.lidar.raycast` out to ``scan_range`` (default 20 m, the LMS100's range;
  the simulated LRF's own 181-beam, 1.10 m geometry is not used); ``inf`` where nothing is
  hit. Noise-free: the fake LMS100 adds its own noise (``noise_std_m``) and rounds to mm.
* ``stalled()``: the last advance was blocked: the robot is in contact with an obstacle and
  moved forward less than half the commanded distance.

Speed limits: the pymunk world clamps commands to its robot's ``v_max`` / ``omega_max``; the
adapter raises them to the Pioneer 3-DX's absolute caps (2.2 m/s, 500 deg/s) so that the
emulated robot does what it is commanded, like the real one. The limits of the gym env (the
action scale) are the env's business. The world's odometry output and its noise are not
used: the fake robot derives its encoder odometry from the true motion.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from acslam_gym.lidar import beam_directions, raycast
from acslam_gym.maps import DEFAULT_MAP, MapSpec, get_map
from acslam_gym.robot import OdometryParams
from acslam_gym.world import World, WorldConfig

from .arcos import P3DX_SH

__all__ = ["LMS100_RANGE_M", "SimulatorWorld"]

log = logging.getLogger(__name__)

#: Range of the LMS100 / LMS111 (m).
LMS100_RANGE_M = 20.0


class SimulatorWorld:
    """The emulator world protocol on a pymunk :class:`~acslam_gym.world.World`.

    Args:
        spec: a map (preset name, ``"procedural"``, a ``.png`` / ``.yaml`` path or a
            :class:`~acslam_gym.maps.MapSpec`).
        world_config: the simulator's configuration (robot radius and mass, contacts); its
            ``dt``/``substeps`` are replaced by ``physics_dt``/1, its speed limits raised to
            the Pioneer's caps, its odometry made noise-free (unused). Default
            :class:`~acslam_gym.world.WorldConfig`.
        seed: seed of the world's generator (``"procedural"`` maps are drawn from it).
        start_pose: the robot's start (x, y, theta); default the map's.
        scan_range: farthest hit (m) :meth:`scan` reports.
        physics_dt: fixed pymunk step (s).
        max_catch_up: the largest time backlog (s) simulated in one :meth:`step` call.

    Attributes:
        spec: the :class:`~acslam_gym.maps.MapSpec`.
        world: the underlying :class:`~acslam_gym.world.World` (for inspection:
            ``path_length``, ``collisions``, ``coverage``).
    """

    def __init__(self, spec: str | Path | MapSpec = DEFAULT_MAP,
                 world_config: WorldConfig | None = None, seed: int = 0, *,
                 start_pose: tuple[float, float, float] | None = None,
                 scan_range: float = LMS100_RANGE_M, physics_dt: float = 0.02,
                 max_catch_up: float = 0.5) -> None:
        if not (math.isfinite(scan_range) and scan_range > 0):
            raise ValueError(f"scan_range must be a positive number of metres, got {scan_range!r}")
        if not (math.isfinite(physics_dt) and 0 < physics_dt <= 0.05):
            raise ValueError(f"physics_dt must be in (0, 0.05] s, got {physics_dt!r}")
        if not (math.isfinite(max_catch_up) and max_catch_up >= physics_dt):
            raise ValueError(f"max_catch_up must be >= physics_dt ({physics_dt} s), got "
                             f"{max_catch_up!r}")
        self.spec: MapSpec = get_map(spec, seed=seed)
        cfg = world_config or WorldConfig()
        robot = replace(cfg.robot,
                        v_max=max(cfg.robot.v_max, P3DX_SH.max_velocity_mm_s / 1000.0),
                        omega_max=max(cfg.robot.omega_max,
                                      math.radians(P3DX_SH.max_rot_velocity_deg_s)))
        self.config = replace(cfg, dt=float(physics_dt), substeps=1, robot=robot,
                              odometry=OdometryParams.noiseless())
        self.scan_range = float(scan_range)
        self.physics_dt = float(physics_dt)
        self.max_catch_up = float(max_catch_up)
        self.rng = np.random.default_rng(seed)
        self.world = World(self.spec, self.config)
        self._start = start_pose
        self.reset(start_pose)

    def reset(self, start_pose: tuple[float, float, float] | None = None) -> None:
        """Put the robot back at ``start_pose`` (default: the one given at construction, else
        the map's) at rest."""
        pose = self._start if start_pose is None else start_pose
        self.world.reset(None if pose is None else np.asarray(pose, dtype=np.float64))
        self._debt = 0.0
        self._stalled = False
        self.sim_time = 0.0

    # ---- world protocol --------------------------------------------------------------------
    def step(self, v: float, omega: float, dt: float) -> None:
        """Advance ``dt`` s of wall-clock time with the commanded ``v`` (m/s), ``omega``
        (rad/s), in whole ``physics_dt`` steps (the remainder carries over)."""
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"velocities must be finite, got v={v!r}, omega={omega!r}")
        if not dt > 0:
            return
        self._debt += float(dt)
        if self._debt > self.max_catch_up:
            log.debug("SimulatorWorld: dropping %.3f s of backlog", self._debt - self.max_catch_up)
            self._debt = self.max_catch_up
        n = int(self._debt / self.physics_dt + 1e-9)
        if n == 0:
            return
        self._debt -= n * self.physics_dt
        w = self.world
        x0, y0, th0 = w.pose_tuple()
        for _ in range(n):
            w.step(v, omega, self.rng)
        x1, y1, _ = w.pose_tuple()
        self.sim_time += n * self.physics_dt
        commanded = abs(v) * n * self.physics_dt
        moved = abs((x1 - x0) * math.cos(th0) + (y1 - y0) * math.sin(th0))
        self._stalled = bool(w.in_contact and commanded > 0 and moved < 0.5 * commanded)

    def pose(self) -> tuple[float, float, float]:
        """True pose (x, y, theta) in the map frame."""
        return self.world.pose_tuple()

    def scan(self, angles: NDArray[np.float64]) -> NDArray[np.float64]:
        """Ranges (m) along robot-frame ``angles`` from the robot centre; ``inf`` for no hit
        within :attr:`scan_range`."""
        a = np.asarray(angles, dtype=np.float64).reshape(-1)
        x, y, th = self.world.pose_tuple()
        ranges, _, _ = raycast(np.array([x, y]), beam_directions(th, a), self.scan_range,
                               self.spec.walls, self.spec.landmarks)
        ranges = np.asarray(ranges, dtype=np.float64)
        ranges[ranges >= self.scan_range] = np.inf
        return ranges

    def stalled(self) -> bool:
        """True if the last advance was blocked by an obstacle."""
        return self._stalled
