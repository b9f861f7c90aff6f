"""The SLAM observation layer: runs a FastSLAM-family filter on the robot's odometry and
landmark observations (the sensor env's :class:`~acslam_gym.sensing.SensorStep`) every step
and adds its estimate to the observation."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from acslam_gym.render import Overlay
from acslam_gym.sensing import SensorStep
from acslam_gym.slam import FILTERS, SLAMParams, make_filter
from acslam_gym.slam.kernels import best_particle

FILTER_NAMES = tuple(FILTERS)


@njit(cache=True)
def nearest_landmarks(means: np.ndarray, x: float, y: float, lo: np.ndarray, hi: np.ndarray,
                      est: np.ndarray, mask: np.ndarray) -> None:
    """Fill ``est`` (K, 2) with the landmark ``means`` (n, 2) nearest to (x, y) first (ties
    in map order), each clipped to ``[lo, hi]``, and ``mask`` with 1 for the rows filled;
    the other rows are zeroed."""
    n = means.shape[0]
    d2 = np.empty(n)
    for i in range(n):
        dx = means[i, 0] - x
        dy = means[i, 1] - y
        d2[i] = dx * dx + dy * dy
    order = np.argsort(d2, kind="mergesort")
    k = min(n, est.shape[0])
    for r in range(est.shape[0]):
        if r < k:
            i = order[r]
            est[r, 0] = min(max(means[i, 0], lo[0]), hi[0])
            est[r, 1] = min(max(means[i, 1], lo[1]), hi[1])
            mask[r] = 1
        else:
            est[r, 0] = 0.0
            est[r, 1] = 0.0
            mask[r] = 0


@njit(cache=True)
def mean_nearest_distance(means: np.ndarray, truth: np.ndarray) -> float:
    """Mean over the estimated landmarks ``means`` (n, 2) of the distance to the nearest
    true landmark in ``truth`` (m, 2) (n, m >= 1)."""
    total = 0.0
    for i in range(means.shape[0]):
        best = np.inf
        for j in range(truth.shape[0]):
            dx = means[i, 0] - truth[j, 0]
            dy = means[i, 1] - truth[j, 1]
            best = min(best, dx * dx + dy * dy)
        total += np.sqrt(best)
    return total / means.shape[0]

@njit(cache=True)
def fill_estimate(poses: np.ndarray, score: np.ndarray, n: int, counts: np.ndarray,
                  means: np.ndarray, use_best: bool, pose: np.ndarray, lo: np.ndarray,
                  hi: np.ndarray, truth: np.ndarray, true_pose: np.ndarray,
                  est_pose: np.ndarray, est: np.ndarray,
                  mask: np.ndarray) -> tuple[float, int, float, float]:
    """The estimate's observation entries in one call, from the filter's particles
    (``poses`` (M, 3), selection ``score`` (M,), landmark ``counts`` (M,) and ``means``
    (M, K, 2), particles ``0..n-1``): with ``use_best`` ``pose`` (3,) receives the pose of
    the particle with the largest score (:func:`~acslam_gym.slam.kernels.best_particle`),
    otherwise it holds the estimate already; ``est_pose`` (3,) float32 is ``pose`` clipped
    to ``[lo, hi]``, ``est`` / ``mask`` the best particle's landmarks by
    :func:`nearest_landmarks`. Returns the map error (:func:`mean_nearest_distance` to
    ``truth``; NaN for an empty map or truth), the number of landmarks in that map and the
    position error (x, y) of ``pose`` from ``true_pose`` (NaN without one: ``true_pose``
    empty)."""
    top = best_particle(score, n)
    if use_best:
        pose[0], pose[1], pose[2] = poses[top, 0], poses[top, 1], poses[top, 2]
    for i in range(3):
        est_pose[i] = min(max(pose[i], lo[i]), hi[i])
    k = counts[top]
    mine = means[top, :k]
    nearest_landmarks(mine, pose[0], pose[1], lo[:2], hi[:2], est, mask)
    dx = dy = np.nan
    if true_pose.shape[0]:
        dx, dy = pose[0] - true_pose[0], pose[1] - true_pose[1]
    if k == 0 or truth.shape[0] == 0:
        return np.nan, k, dx, dy
    return mean_nearest_distance(mine, truth), k, dx, dy


_NO_POSE = np.zeros(0)

#: Poses in the estimate's frame are bounded by this margin (m) around the map.
POSE_MARGIN = 5.0


class SLAMLayer:
    """The SLAM observation layer of a sensor env: runs a FastSLAM-family filter on each
    :class:`~acslam_gym.sensing.SensorStep` the env publishes (``sensor_step``) and adds its
    estimate to the observation. :class:`~acslam_gym.envs.explore.ACSLAMExploreEnv` and the
    :class:`SLAMObservation` wrapper are this layer over a sensor env.

    The filter (``"acslam"`` by default, or ``"fastslam1"``, ``"fastslam2"``, ``"ceslam"``)
    starts at the true start pose (the reset step's ``true_pose``, or the sensor env's
    ``start_pose`` for backends without ground truth): the estimate's frame is the world
    frame, anchored where the robot starts, so estimates and truth compare directly. Its
    random numbers come from a Generator seeded from the sensor env's ``np_random`` on every
    reset.

    Observation keys added:

    | key | shape | meaning |
    |-----|-------|---------|
    | ``est_pose`` | (3,) | estimated pose (x, y, theta) (best particle by default) |
    | ``est_landmarks`` | (K, 2) | the best particle's landmark means, nearest first, padded |
    | ``est_landmarks_mask`` | (K,) int8 | 1 where ``est_landmarks`` holds a landmark |
    | ``n_particles`` | (1,) | the current population size |

    ``info`` gains ``ess``, ``n_particles``, ``est_pose``, ``pose_error_m`` and
    ``map_error_m`` (mean distance from each estimated landmark to the nearest true one; NaN
    when the sensor env has no ground truth or the map is empty), ``n_est_landmarks``.

    Rendering: the layer is one of the sensor env's overlay sources
    (:mod:`acslam_gym.render`): the particles, the estimated pose and path, the best
    particle's landmarks with their 2-sigma covariance ellipses, and the status entries
    pose error, particles and ESS. In ``"human"`` mode it shows the frame after its own
    update, so a frame never shows the filter one step behind the robot.
    """

    def __init__(
        self,
        sensors: gym.Env,
        filter: str = "acslam",
        params: SLAMParams | None = None,
        max_map_landmarks: int = 64,
        known_correspondence: bool = False,
        estimate: str = "best",
    ) -> None:
        if filter not in FILTER_NAMES:
            raise ValueError(f"filter must be one of {FILTER_NAMES}, got {filter!r}")
        if estimate not in ("best", "mean"):
            raise ValueError(f"estimate must be 'best' or 'mean', got {estimate!r}")
        if int(max_map_landmarks) != max_map_landmarks or max_map_landmarks < 1:
            raise ValueError(
                f"max_map_landmarks must be an integer >= 1, got {max_map_landmarks!r}"
            )
        if params is None:
            lidar = getattr(sensors, "world_config", None)
            kw: dict[str, Any] = {}
            if lidar is not None:
                lp = lidar.lidar
                kw = {"max_range": float(lp.max_range), "fov": float(lp.fov)}
                odo = lidar.odometry
                if odo.is_noiseless:
                    params = SLAMParams.noise_free(**kw)
            params = params or SLAMParams.paper(**kw)
        if known_correspondence:
            from dataclasses import replace

            params = replace(params, known_correspondence=True)
        self.sensors = sensors
        self.filter_name = filter
        self.params = params
        self.estimate = estimate
        self.max_map_landmarks = int(max_map_landmarks)
        #: The running filter (None before the first reset).
        self.slam = None
        w, h = getattr(getattr(sensors, "map_spec", None), "size", (POSE_MARGIN, POSE_MARGIN))
        lo = np.array([-POSE_MARGIN, -POSE_MARGIN, -np.pi], dtype=np.float32)
        hi = np.array([w + POSE_MARGIN, h + POSE_MARGIN, np.pi], dtype=np.float32)
        k = self.max_map_landmarks
        self.observation_space = spaces.Dict(
            {
                **sensors.observation_space.spaces,
                "est_pose": spaces.Box(lo, hi, dtype=np.float32),
                "est_landmarks": spaces.Box(
                    np.tile(lo[:2], (k, 1)), np.tile(hi[:2], (k, 1)), dtype=np.float32
                ),
                "est_landmarks_mask": spaces.Box(0, 1, shape=(k,), dtype=np.int8),
                "n_particles": spaces.Box(0.0, 1000.0, shape=(1,), dtype=np.float32),
            }
        )
        self._lo, self._hi = lo, hi
        self._lo64, self._hi64 = lo.astype(np.float64), hi.astype(np.float64)
        self._est_path: list[np.ndarray] = []
        #: true landmark positions (K, 2); no rows without ground truth
        self._truth = np.zeros((0, 2))
        self._status: dict[str, str] = {}
        self._renders = False  # the sensor env draws frames (the overlay is kept then)
        if hasattr(sensors, "add_overlay_source"):
            sensors.add_overlay_source(self)
            sensors.human_frames_by_wrapper = True

    def _sensor_step(self) -> SensorStep:
        step = getattr(self.sensors, "sensor_step", None)
        if not isinstance(step, SensorStep):
            raise TypeError(
                f"the SLAM layer reads the sensor env's sensor_step (an "
                f"acslam_gym.sensing.SensorStep) after every reset and step; "
                f"{type(self.sensors).__name__} has {type(step).__name__}"
            )
        return step

    def reset(self, obs: dict, info: dict) -> tuple[dict, dict]:
        """Start the filter after the sensor env's reset; ``(obs, info)`` are that reset's,
        returned with the estimate added."""
        sensors = self.sensors
        step = self._sensor_step()
        rng = np.random.default_rng(int(sensors.np_random.integers(2**63 - 1)))
        self.slam = make_filter(self.filter_name, self.params, rng=rng)
        # the estimate's frame: anchored at the true start (simulation) or at the start pose
        # the backend reports (the real robot's odometry origin)
        start = step.true_pose if step.true_pose is not None else sensors.start_pose
        self.slam.reset(np.asarray(start, dtype=np.float64), rng=rng)
        self._est_path = []
        self._renders = getattr(sensors, "render_mode", None) is not None
        spec = getattr(sensors, "map_spec", None)
        self._truth = (np.ascontiguousarray(spec.landmarks[:, :2], dtype=np.float64)
                       if spec is not None and spec.n_landmarks else np.zeros((0, 2)))
        out = self.augment(obs, info, step)
        self._human_frame()
        return out

    def step(self, obs: dict, info: dict) -> tuple[dict, dict]:
        """Run the filter on the sensor env's last step (Eq. 3-16 of the chosen filter);
        ``(obs, info)`` are that step's, returned with the estimate added."""
        step = self._sensor_step()
        ids = None
        if self.params.known_correspondence:
            if step.landmark_ids is None:
                raise ValueError("known_correspondence needs landmark ids, and this sensor "
                                 "env reports none (sensor_step.landmark_ids is None)")
            ids = step.landmark_ids
        lm = step.landmarks
        self.slam.step(step.odometry, lm[:, 0], lm[:, 1], ids)
        out = self.augment(obs, info, step)
        self._human_frame()
        return out

    def augment(self, obs: dict, info: dict, step: SensorStep) -> tuple[dict, dict]:
        """Add the estimate's keys to ``obs`` and ``info`` (in place; both are returned).

        The arrays added are the step's own (fresh each step, so an observation can be
        kept); they are filled by one compiled call (:func:`fill_estimate`)."""
        slam = self.slam
        ps = slam.particles
        k = self.max_map_landmarks
        use_best = self.estimate == "best"
        pose = np.empty(3) if use_best else slam.mean_pose()
        est_pose = np.empty(3, dtype=np.float32)
        est = np.empty((k, 2), dtype=np.float32)
        mask = np.empty(k, dtype=np.int8)
        poses, _, counts, means = ps.state()[:4]
        n_particles = ps.n
        true_pose = step.true_pose
        map_error, n_landmarks, dx, dy = fill_estimate(
            poses, slam.scores, n_particles, counts, means, use_best, pose, self._lo64,
            self._hi64, self._truth, _NO_POSE if true_pose is None else true_pose, est_pose,
            est, mask)
        obs["est_pose"] = est_pose
        obs["est_landmarks"] = est
        obs["est_landmarks_mask"] = mask
        obs["n_particles"] = np.array([n_particles], dtype=np.float32)
        info["ess"] = slam.ess
        info["n_particles"] = n_particles
        info["est_pose"] = pose
        info["n_est_landmarks"] = n_landmarks
        info["pose_error_m"] = math.hypot(dx, dy) if true_pose is not None else math.nan
        info["map_error_m"] = map_error
        if self._renders:
            self._publish_overlay(pose, info)
        return obs, info

    def _publish_overlay(self, pose: np.ndarray, info: dict) -> None:
        """Keep what a frame needs (only when the base env renders)."""
        self._est_path.append(pose[:2].copy())
        status = {"particles": str(int(info["n_particles"])), "ESS": f"{info['ess']:.1f}"}
        if math.isfinite(info["pose_error_m"]):
            status = {"pose error": f"{100.0 * info['pose_error_m']:.1f} cm", **status}
        self._status = status

    def render_overlay(self) -> Overlay | None:
        """The filter's layers (the overlay protocol of :mod:`acslam_gym.render`)."""
        slam = self.slam
        if slam is None or not self._est_path:
            return None
        means, covs = slam.landmark_map()
        pose = slam.best_pose() if self.estimate == "best" else slam.mean_pose()
        return Overlay(
            particles=np.asarray(slam.poses),
            est_pose=pose,
            est_path=np.asarray(self._est_path),
            est_landmarks=means,
            est_landmark_covs=covs,
            status=dict(self._status),
        )

    def _human_frame(self) -> None:
        base = self.sensors
        if getattr(base, "render_mode", None) == "human" and getattr(
                base, "human_frames_by_wrapper", False):
            base.render()


class SLAMObservation(gym.Wrapper):
    """:class:`SLAMLayer` as a wrapper, for a sensor env of your own (or the real robot's):
    the wrapped env's ``unwrapped`` must publish a :class:`~acslam_gym.sensing.SensorStep`
    as ``sensor_step`` after every reset and step (``ACSLAMSensors-v0`` and
    ``ACSLAMRealSensorsEnv`` do), and ``np_random``; ``start_pose`` where its steps carry no
    ``true_pose``; ``map_spec`` and ``world_config`` if it has them (the pose bounds, the
    filter's sensor model). The observation keys and ``info`` entries added are
    :class:`SLAMLayer`'s. ``ACSLAMExplore-v0`` is this layer over ``ACSLAMSensors-v0`` as
    one env (:class:`~acslam_gym.envs.explore.ACSLAMExploreEnv`).
    """

    def __init__(
        self,
        env: gym.Env,
        filter: str = "acslam",
        params: SLAMParams | None = None,
        max_map_landmarks: int = 64,
        known_correspondence: bool = False,
        estimate: str = "best",
    ) -> None:
        super().__init__(env)
        self.layer = SLAMLayer(env.unwrapped, filter=filter, params=params,
                               max_map_landmarks=max_map_landmarks,
                               known_correspondence=known_correspondence, estimate=estimate)
        self.observation_space = self.layer.observation_space

    @property
    def slam(self):
        """The running filter (None before the first reset)."""
        return self.layer.slam

    @property
    def params(self) -> SLAMParams:
        return self.layer.params

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.layer.reset(dict(obs), dict(info))

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs, info = self.layer.step(dict(obs), dict(info))
        return obs, reward, terminated, truncated, info
