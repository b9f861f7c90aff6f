"""The physical world: a pymunk space with static walls and landmarks and a
differential-drive robot, plus the robot's sensors (LRF, landmark extractor, odometry).

The space is rebuilt on every :meth:`World.reset` because pymunk's contact cache is hidden
state. Commanded velocities are applied inside the body's ``velocity_func``, before the
contact solver runs, so contacts stay physical: the robot slides along walls and cannot be
pushed through them (a kinematic body or ``body.velocity`` set between steps would pass
through walls). A consequence: a new command takes effect one physics substep later
(``dt / substeps``, 25 ms by default), like a motor controller's latency.

Per map the world prepares its sensors once: a :class:`~acslam_gym.lidar.LidarScene` (the
shapes bucketed by position) and a :class:`~acslam_gym.landmarks.LandmarkExtractor`; the
coverage grid precomputes its scan windows. The scan, the extraction and the coverage update
of a step are compiled kernels (see those modules).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk
from numpy.typing import NDArray
from pymunk._chipmunk import lib as _cp

from .angles import wrap_angle
from .coverage import CoverageGrid
from .landmarks import ExtractorParams, LandmarkExtractor
from .lidar import Lidar, LidarParams, LidarScene
from .maps.procedural import _point_segment_distance
from .maps.spec import MapSpec
from .robot import OdometryParams, RobotParams
from .sensing import SensorStep

_STATIC_FILTER = pymunk.ShapeFilter(categories=0b01)
_ROBOT_FILTER = pymunk.ShapeFilter(categories=0b10, mask=0b01)
_QUERY_STATIC = pymunk.ShapeFilter(mask=0b01)

#: A robot closer than this (m) beyond its radius to an obstacle is "in contact".
CONTACT_TOLERANCE = 2e-3

_TWO_PI = 2.0 * math.pi

# Chipmunk's C functions behind pymunk's Body and Space (what the pymunk properties and
# Space.step call). Space.step's Python side only manages shapes added or removed during a
# step and post-step callbacks; this world has neither, so a substep is one cpSpaceStep, and
# the pose is read without building Vec2d objects (a control step is 4 substeps).
_SPACE_STEP = _cp.cpSpaceStep
_BODY_POSITION = _cp.cpBodyGetPosition
_BODY_ANGLE = _cp.cpBodyGetAngle
_SET_VELOCITY = _cp.cpBodySetVelocity
_SET_ANGULAR_VELOCITY = _cp.cpBodySetAngularVelocity


def _wrap(a: float) -> float:
    """:func:`acslam_gym.angles.wrap_angle` of one float (same result, without numpy)."""
    return math.pi - (math.pi - a) % _TWO_PI


@dataclass(frozen=True)
class WorldConfig:
    """Everything about the simulation that is not the map.

    Attributes:
        dt: control period (s): one env step.
        substeps: physics steps per control step (keeps contacts accurate at full speed).
        robot, lidar, odometry, extractor: component parameters.
        coverage_resolution: cell size (m) of the ground-truth coverage grid.
    """

    dt: float = 0.1
    substeps: int = 4
    robot: RobotParams = field(default_factory=RobotParams)
    lidar: LidarParams = field(default_factory=LidarParams)
    odometry: OdometryParams = field(default_factory=OdometryParams)
    extractor: ExtractorParams = field(default_factory=ExtractorParams)
    coverage_resolution: float = 0.05

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"WorldConfig.dt must be > 0 s, got {self.dt!r}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f"WorldConfig.substeps must be an integer >= 1, got {self.substeps!r}")

    @classmethod
    def noiseless(cls, **kw) -> WorldConfig:
        """No odometry and no range noise (the paper's Case II)."""
        return cls(lidar=LidarParams.noiseless(), odometry=OdometryParams.noiseless(), **kw)


class World:
    """A map, a robot and its sensors, stepped at the control period ``config.dt``."""

    def __init__(self, spec: MapSpec, config: WorldConfig | None = None) -> None:
        self.spec = spec
        self.config = config or WorldConfig()
        self.lidar = Lidar(self.config.lidar)
        self._walls = spec.walls
        self._circles = spec.landmarks
        self._scene = self.lidar.scene(self._walls, self._circles)
        self._extractor = LandmarkExtractor(
            self.lidar.angles, self.lidar.params.max_range, self.config.extractor
        )
        n_beams = self.lidar.angles.shape[0]
        self._wall_hit = np.empty(n_beams, dtype=np.int64)  # per-step work buffers
        self._landmark_hit = np.empty(n_beams, dtype=np.int64)
        odo = self.config.odometry
        self._odo_std = None if odo.is_noiseless else tuple(odo.std.tolist())
        self.space: pymunk.Space | None = None
        self.body: pymunk.Body | None = None
        self._cmd = (0.0, 0.0)
        self.coverage: CoverageGrid | None = None
        self.in_contact = False
        self.collisions = 0
        self.time = 0.0
        self.path_length = 0.0

    @property
    def lidar_scene(self) -> LidarScene:
        """The map's walls and landmarks as the lidar scans them (built once per map)."""
        return self._scene

    @property
    def landmark_extractor(self) -> LandmarkExtractor:
        """The landmark extractor of this world's lidar."""
        return self._extractor

    # ------------------------------------------------------------------ building
    def clearance(self, xy: NDArray[np.float64]) -> float:
        """Distance from a point to the nearest obstacle surface (m)."""
        p = np.asarray(xy, dtype=np.float64).reshape(1, 2)
        d = np.inf
        if len(self._walls):
            d = min(d, float(_point_segment_distance(p, self._walls).min()))
        if len(self._circles):
            c = self._circles
            d = min(d, float(np.min(np.hypot(c[:, 0] - p[0, 0], c[:, 1] - p[0, 1]) - c[:, 2])))
        return d

    def _build_space(self, pose: NDArray[np.float64]) -> None:
        rp = self.config.robot
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.iterations = 10
        space.collision_slop = 5e-4
        static = space.static_body
        shapes: list[pymunk.Shape] = []
        for x0, y0, x1, y1 in self._walls:
            shapes.append(pymunk.Segment(static, (x0, y0), (x1, y1), 0.0))
        for x, y, r in self._circles:
            shapes.append(pymunk.Circle(static, float(r), offset=(float(x), float(y))))
        for s in shapes:
            s.friction = 0.0
            s.elasticity = 0.0
            s.filter = _STATIC_FILTER
        body = pymunk.Body(rp.mass, pymunk.moment_for_circle(rp.mass, 0.0, rp.radius))
        body.position = (float(pose[0]), float(pose[1]))
        body.angle = float(pose[2])
        robot_shape = pymunk.Circle(body, rp.radius)
        robot_shape.friction = 0.0
        robot_shape.elasticity = 0.0
        robot_shape.filter = _ROBOT_FILTER

        c_body = body._body

        def velocity_func(b: pymunk.Body, gravity, damping, dt) -> None:
            v, w = self._cmd
            a = _BODY_ANGLE(c_body)
            _SET_VELOCITY(c_body, (v * math.cos(a), v * math.sin(a)))
            _SET_ANGULAR_VELOCITY(c_body, w)

        body.velocity_func = velocity_func
        space.add(*shapes, body, robot_shape)
        self.space, self.body, self._robot_shape = space, body, robot_shape
        self._c_space, self._c_body = space._space, c_body

    def reset(self, start_pose: NDArray[np.float64] | None = None) -> None:
        """Rebuild the space with the robot at ``start_pose`` (default: the map's)."""
        pose = np.asarray(self.spec.start_pose if start_pose is None else start_pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(
                f"start_pose must be 3 finite numbers (x, y, theta), got {start_pose!r}"
            )
        w, h = self.spec.size
        if not (0 <= pose[0] <= w and 0 <= pose[1] <= h):
            raise ValueError(f"start_pose {pose.tolist()} lies outside the {w} m x {h} m map")
        rp = self.config.robot
        clear = self.clearance(pose[:2])
        if clear < rp.radius:
            raise ValueError(
                f"start_pose {pose.tolist()} puts the robot (radius {rp.radius} m) into an "
                f"obstacle: clearance {clear:.3f} m"
            )
        pose = pose.copy()
        pose[2] = wrap_angle(pose[2])
        self._build_space(pose)
        self._cmd = (0.0, 0.0)
        self.coverage = CoverageGrid(
            self.spec,
            self.lidar.angles,
            self.lidar.params.max_range,
            self.config.coverage_resolution,
            start=(pose[0], pose[1]),
        )
        self.in_contact = False
        self.collisions = 0
        self.time = 0.0
        self.path_length = 0.0

    # ------------------------------------------------------------------ state
    @property
    def pose(self) -> NDArray[np.float64]:
        """True pose (x, y, theta), theta wrapped to (-pi, pi]."""
        return np.array(self.pose_tuple())

    def pose_tuple(self) -> tuple[float, float, float]:
        """:attr:`pose` as Python floats (cheaper when no array is needed)."""
        p = _BODY_POSITION(self._c_body)
        return p.x, p.y, _wrap(_BODY_ANGLE(self._c_body))

    # ------------------------------------------------------------------ stepping
    def step(self, v: float, omega: float, rng: np.random.Generator) -> NDArray[np.float64]:
        """Drive with the commanded twist for one control period.

        Returns the noisy odometry increment (dx, dy, dtheta) the encoders report, in the
        robot frame at the previous pose.
        """
        if self.space is None:
            raise RuntimeError("World.step called before reset")
        cfg = self.config
        rp = cfg.robot
        v = min(max(float(v), -rp.v_max), rp.v_max)
        omega = min(max(float(omega), -rp.omega_max), rp.omega_max)
        self._cmd = (v, omega)
        h = cfg.dt / cfg.substeps
        slip = cfg.odometry.wheel_slip
        c_space, c_body = self._c_space, self._c_body
        p = _BODY_POSITION(c_body)
        x0, y0 = p.x, p.y
        a0 = _BODY_ANGLE(c_body)
        dist = 0.0
        ix = iy = ith = 0.0
        for _ in range(cfg.substeps):
            _SPACE_STEP(c_space, h)
            p = _BODY_POSITION(c_body)
            x1, y1 = p.x, p.y
            a1 = _BODY_ANGLE(c_body)
            ds = (x1 - x0) * math.cos(a0) + (y1 - y0) * math.sin(a0)
            dth = a1 - a0
            if slip:  # blocked wheels slip: encoders see part of the commanded motion
                ds += slip * (v * h - ds)
                dth += slip * (omega * h - dth)
            ix += ds * math.cos(ith)
            iy += ds * math.sin(ith)
            ith += dth
            dist += math.hypot(x1 - x0, y1 - y0)
            x0, y0, a0 = x1, y1, a1
        self.time += cfg.dt
        self.path_length += dist
        near = self.space.point_query_nearest(
            (x0, y0), rp.radius + CONTACT_TOLERANCE, _QUERY_STATIC
        )
        contact = near is not None and near.distance < rp.radius + CONTACT_TOLERANCE
        if contact and not self.in_contact:
            self.collisions += 1
        self.in_contact = contact
        if self._odo_std is not None:  # increment + N(0, 1) * std, per component
            (nx, ny, nth), (sx, sy, sth) = rng.normal(0.0, 1.0, 3).tolist(), self._odo_std
            ix, iy, ith = ix + nx * sx, iy + ny * sy, ith + nth * sth
        return np.array([ix, iy, _wrap(ith)])

    def sense(self, rng: np.random.Generator,
              odometry: NDArray[np.float64] | None = None) -> SensorStep:
        """Scan from the current true pose and extract landmark observations: the
        :class:`~acslam_gym.sensing.SensorStep` of this pose with the ``odometry`` increment
        that led here (zeros if None), the true ids of the landmarks (the landmark the middle
        beam of each extraction hit, -1 if none) and the true pose."""
        pose = self.pose_tuple()
        ranges = np.empty(self._wall_hit.shape[0])
        self.lidar.scan_scene_into(pose, self._scene, rng,
                                   (ranges, self._wall_hit, self._landmark_hit))
        ex = self._extractor
        n = ex.extract_into(ranges)
        return SensorStep(
            odometry=np.zeros(3) if odometry is None else odometry,
            landmarks=ex.found[:n, :2].copy(),
            landmark_ids=self._landmark_hit[ex.found_beams[:n, 2]],
            scan=ranges,
            true_pose=np.array(pose),
        )
