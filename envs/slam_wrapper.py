"""The SLAM observation layer: runs a FastSLAM-family filter on the robot's odometry and
landmark observations every step and adds its estimate to the observation."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from acslam_gym.render import Overlay
from acslam_gym.slam import FILTERS, SLAMParams, make_filter

FILTER_NAMES = tuple(FILTERS)

#: Poses in the estimate's frame are bounded by this margin (m) around the map.
POSE_MARGIN = 5.0


class SLAMObservation(gym.Wrapper):
    """Adds a SLAM estimate to a sensor env's observation (a full ``gym.Wrapper``: it reads
    the odometry and landmark observations the base env reports in ``info``).

    The filter (``"acslam"`` by default, or ``"fastslam1"``, ``"fastslam2"``, ``"ceslam"``)
    starts at the true start pose (``info["true_pose"]`` at reset, or ``info["start_pose"]``
    for backends without ground truth): the estimate's frame is the world frame, anchored where
    the robot starts, so estimates and truth compare directly. Its random numbers come from
    a Generator seeded from the base env's ``np_random`` on every reset.

    Observation keys added:

    | key | shape | meaning |
    |-----|-------|---------|
    | ``est_pose`` | (3,) | estimated pose (x, y, theta) (best particle by default) |
    | ``est_landmarks`` | (K, 2) | the best particle's landmark means, nearest first, padded |
    | ``est_landmarks_mask`` | (K,) int8 | 1 where ``est_landmarks`` holds a landmark |
    | ``n_particles`` | (1,) | the current population size |

    ``info`` gains ``ess``, ``n_particles``, ``est_pose``, ``pose_error_m`` and
    ``map_error_m`` (mean distance from each estimated landmark to the nearest true one; NaN
    when the base env has no ground truth or the map is empty), ``n_est_landmarks``.

    Rendering: the wrapper is one of the base env's overlay sources
    (:mod:`acslam_gym.render`): the particles, the estimated pose and path, the best
    particle's landmarks with their 2-sigma covariance ellipses, and the status entries
    pose error, particles and ESS. In ``"human"`` mode it shows the frame after its own
    update, so a frame never shows the filter one step behind the robot.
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
        if filter not in FILTER_NAMES:
            raise ValueError(f"filter must be one of {FILTER_NAMES}, got {filter!r}")
        if estimate not in ("best", "mean"):
            raise ValueError(f"estimate must be 'best' or 'mean', got {estimate!r}")
        if int(max_map_landmarks) != max_map_landmarks or max_map_landmarks < 1:
            raise ValueError(
                f"max_map_landmarks must be an integer >= 1, got {max_map_landmarks!r}"
            )
        base = env.unwrapped
        if params is None:
            lidar = getattr(base, "world_config", None)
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
        self.filter_name = filter
        self.params = params
        self.estimate = estimate
        self.max_map_landmarks = int(max_map_landmarks)
        self.slam = None
        w, h = getattr(getattr(base, "map_spec", None), "size", (POSE_MARGIN, POSE_MARGIN))
        lo = np.array([-POSE_MARGIN, -POSE_MARGIN, -np.pi], dtype=np.float32)
        hi = np.array([w + POSE_MARGIN, h + POSE_MARGIN, np.pi], dtype=np.float32)
        k = self.max_map_landmarks
        self.observation_space = spaces.Dict(
            {
                **env.observation_space.spaces,
                "est_pose": spaces.Box(lo, hi, dtype=np.float32),
                "est_landmarks": spaces.Box(
                    np.tile(lo[:2], (k, 1)), np.tile(hi[:2], (k, 1)), dtype=np.float32
                ),
                "est_landmarks_mask": spaces.Box(0, 1, shape=(k,), dtype=np.int8),
                "n_particles": spaces.Box(0.0, 1000.0, shape=(1,), dtype=np.float32),
            }
        )
        self._lo, self._hi = lo, hi
        self._est_path: list[np.ndarray] = []
        self._truth: np.ndarray | None = None  # true landmark positions (K, 2), if known
        self._status: dict[str, str] = {}
        if hasattr(base, "add_overlay_source"):
            base.add_overlay_source(self)
            base.human_frames_by_wrapper = True

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        rng = np.random.default_rng(int(self.env.unwrapped.np_random.integers(2**63 - 1)))
        self.slam = make_filter(self.filter_name, self.params, rng=rng)
        # the estimate's frame: anchored at the true start (simulation) or at the start pose
        # the backend reports (the real robot's odometry origin)
        start = info["true_pose"] if "true_pose" in info else info["start_pose"]
        self.slam.reset(np.asarray(start, dtype=np.float64), rng=rng)
        self._est_path = []
        spec = getattr(self.env.unwrapped, "map_spec", None)
        self._truth = (np.ascontiguousarray(spec.landmarks[:, :2], dtype=np.float64)
                       if spec is not None and spec.n_landmarks else None)
        out = self._augment(obs, info)
        self._human_frame()
        return out

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        lm = np.asarray(info["landmark_obs"], dtype=np.float64).reshape(-1, 2)
        ids = np.asarray(info["landmark_ids"]) if self.params.known_correspondence else None
        self.slam.step(np.asarray(info["odometry"], dtype=np.float64), lm[:, 0], lm[:, 1], ids)
        obs, info = self._augment(obs, info)
        self._human_frame()
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ internals
    def _augment(self, obs: dict, info: dict):
        slam = self.slam
        pose = slam.best_pose() if self.estimate == "best" else slam.mean_pose()
        means = slam.landmark_means()
        n = len(means)
        k = self.max_map_landmarks
        est = np.zeros((k, 2), dtype=np.float32)
        mask = np.zeros(k, dtype=np.int8)
        if n:
            dx = means[:, 0] - pose[0]
            dy = means[:, 1] - pose[1]
            order = np.argsort(dx * dx + dy * dy, kind="stable")[:k]
            est[: order.size] = np.minimum(np.maximum(means[order], self._lo[:2]), self._hi[:2])
            mask[: order.size] = 1
        obs = dict(obs)
        obs["est_pose"] = np.minimum(np.maximum(pose, self._lo), self._hi).astype(np.float32)
        obs["est_landmarks"] = est
        obs["est_landmarks_mask"] = mask
        obs["n_particles"] = np.array([slam.n_particles], dtype=np.float32)
        info = dict(info)
        info["ess"] = float(slam.ess)
        info["n_particles"] = int(slam.n_particles)
        info["est_pose"] = pose
        info["n_est_landmarks"] = n
        true_pose = info.get("true_pose")
        info["pose_error_m"] = (math.hypot(pose[0] - true_pose[0], pose[1] - true_pose[1])
                                if true_pose is not None else float("nan"))
        info["map_error_m"] = self._map_error(means)
        self._publish_overlay(pose, info)
        return obs, info

    def _map_error(self, means: np.ndarray) -> float:
        truth = self._truth
        if truth is None or not len(means):
            return float("nan")
        dx = means[:, 0:1] - truth[:, 0]
        dy = means[:, 1:2] - truth[:, 1]
        d2 = dx * dx
        d2 += dy * dy
        return float(np.sqrt(d2.min(axis=1)).mean())

    def _publish_overlay(self, pose: np.ndarray, info: dict) -> None:
        """Keep what a frame needs (only when the base env renders)."""
        if getattr(self.env.unwrapped, "render_mode", None) is None:
            return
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
        base = self.env.unwrapped
        if getattr(base, "render_mode", None) == "human" and getattr(
                base, "human_frames_by_wrapper", False):
            base.render()
