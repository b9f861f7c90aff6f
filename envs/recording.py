"""Record a :class:`acslam_gym.slam.SLAMLog` from the simulated robot (``ACSLAMSensors-v0``).

The Table 1 runs (Case I of the paper) drive the ``case1`` map's closed tour
(``map_spec.meta["tour"]``) with a simple waypoint controller and record, per 0.1 s step,
the odometry increment, the extracted landmark observations (range, bearing) with their
true ids (``-1`` for a false extraction), the ground-truth pose, and the true landmarks.
All four filters are then run on the same recorded inputs (:func:`run_filter_on_log`).

The controller (:class:`WaypointController`) steers on the TRUE pose: the trajectory is
the experiment's fixed input, the same for every filter, as in the paper ("same trajectory
for all four filters"); the filters only see odometry and observations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

import acslam_gym  # noqa: F401  (registers the env ids)
from acslam_gym.angles import wrap_angle
from acslam_gym.slam import SLAMLog


@dataclass(frozen=True)
class WaypointController:
    """Turn-then-drive pursuit of a closed list of waypoints, in normalised env actions.

    Attributes:
        speed: forward command in [0, 1] of ``v_max`` when facing the waypoint.
        turn_gain: omega command per radian of heading error (clipped to [-1, 1]).
        reach: distance (m) at which the next waypoint becomes the goal.
        slow_angle: heading error (rad) beyond which the robot turns on the spot.
    """

    speed: float = 0.5
    turn_gain: float = 1.5
    reach: float = 0.12
    slow_angle: float = math.radians(35.0)

    def __post_init__(self) -> None:
        if not 0.0 < self.speed <= 1.0:
            raise ValueError(f"WaypointController.speed must be in (0, 1], got {self.speed!r}")
        for name in ("turn_gain", "reach", "slow_angle"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"WaypointController.{name} must be > 0, got {v!r}")

    def action(self, pose: ArrayLike, goal: ArrayLike) -> np.ndarray:
        """The normalised (v, omega) action that steers ``pose`` towards ``goal``."""
        x, y, th = np.asarray(pose, dtype=np.float64)[:3]
        gx, gy = np.asarray(goal, dtype=np.float64)[:2]
        err = float(wrap_angle(math.atan2(gy - y, gx - x) - th))
        omega = max(-1.0, min(1.0, self.turn_gain * err))
        v = self.speed * max(0.0, math.cos(err)) if abs(err) < self.slow_angle else 0.0
        return np.array([v, omega], dtype=np.float32)


def record_tour(
    map: str = "case1",
    noise: str = "paper",
    seed: int = 0,
    steps: int = 1000,
    controller: WaypointController | None = None,
    tour: ArrayLike | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> SLAMLog:
    """Drive the map's tour (``meta["tour"]`` unless ``tour`` is given) for ``steps`` steps
    and return the recorded log (odometry, observations with ids, true poses, landmarks).

    The robot starts at the map's start pose and goes round the tour's waypoints, starting
    with the one after the nearest to the start, lap after lap. ``seed`` seeds the env
    (``env.reset(seed=seed)``: all the simulated noise).
    """
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    steps = int(steps)
    ctrl = controller or WaypointController()
    env = gym.make("ACSLAMSensors-v0", map=map, noise=noise, coverage_threshold=1.0,
                   max_steps=steps + 1, **(env_kwargs or {}))
    try:
        base = env.unwrapped
        spec = base.map_spec
        if tour is None:
            if "tour" not in spec.meta:
                raise ValueError(f"map {spec.name!r} has no meta['tour']; pass tour=")
            tour = spec.meta["tour"]
        wps = np.asarray(tour, dtype=np.float64).reshape(-1, 2)
        if len(wps) < 2:
            raise ValueError(f"a tour needs >= 2 waypoints, got {len(wps)}")
        _, info = env.reset(seed=int(seed))
        pose = np.asarray(info["true_pose"], dtype=np.float64)
        k = (int(np.argmin(np.hypot(*(wps - pose[:2]).T))) + 1) % len(wps)
        odometry = np.empty((steps, 3))
        poses = np.empty((steps + 1, 3))
        poses[0] = pose
        ranges: list[np.ndarray] = []
        bearings: list[np.ndarray] = []
        ids: list[np.ndarray] = []
        laps = 0
        for t in range(steps):
            if math.hypot(*(wps[k] - pose[:2])) < ctrl.reach:
                k = (k + 1) % len(wps)
                laps += k == 1
            _, _, _, _, info = env.step(ctrl.action(pose, wps[k]))
            pose = np.asarray(info["true_pose"], dtype=np.float64)
            poses[t + 1] = pose
            odometry[t] = np.asarray(info["odometry"], dtype=np.float64)
            lm = np.asarray(info["landmark_obs"], dtype=np.float64).reshape(-1, 2)
            ranges.append(lm[:, 0].copy())
            bearings.append(lm[:, 1].copy())
            ids.append(np.asarray(info["landmark_ids"], dtype=np.int64).reshape(-1))
        lms = np.asarray(spec.landmarks, dtype=np.float64)
        dt = float(base.world_config.dt)
        return SLAMLog.from_steps(
            odometry, ranges, bearings, ids, dt=dt, true_poses=poses,
            true_landmarks=lms[:, :2].copy(), true_landmark_ids=np.arange(len(lms)),
            metadata={"source": "acslam_gym.envs.recording.record_tour", "map": spec.name,
                      "noise": noise, "seed": int(seed), "steps": steps,
                      "tour": wps.tolist(), "laps_completed": int(laps),
                      "collisions": int(info["collisions"])},
        )
    finally:
        env.close()
