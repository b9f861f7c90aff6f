"""The contract of one sensor step: what a robot's sensors yield per control period.

A :class:`SensorStep` is produced by the simulated world (:meth:`acslam_gym.world.World.sense`,
through ``ACSLAMSensors-v0``) and by the real robot (``ACSLAMRealSensorsEnv``) alike, and
consumed by the SLAM layer (:class:`acslam_gym.envs.slam_wrapper.SLAMLayer`): a sensor env
publishes the step it just took as its ``sensor_step`` attribute, and its observation dict is
filled from it (:func:`fill_sensor_observation`).

Every array of a step is its own (a step never shares memory with the next one), so a step
or the observation and info built from it can be kept.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(slots=True)
class SensorStep:
    """One control period's sensor output (treat it as read-only).

    Attributes:
        odometry: (3,) encoder increment (dx m, dy m, dtheta rad) in the previous robot frame
            (zeros at reset).
        landmarks: (n, 2) landmark observations (range m, bearing rad) in the robot frame,
            the input of the SLAM filters' Eq. 4-7.
        landmark_ids: (n,) int64 true map index of each observation (-1 where the extraction
            matches no landmark), or None where correspondences are unknown (a real robot).
        scan: (B,) laser ranges (m), ``max_range`` where nothing was hit.
        true_pose: (3,) true pose (x, y, theta) of the scan, or None without ground truth.
        landmarks_dropped: extracted landmarks beyond the observation's capacity (see
            :meth:`nearest`).
    """

    odometry: FloatArray
    landmarks: FloatArray
    landmark_ids: NDArray[np.int64] | None
    scan: FloatArray
    true_pose: FloatArray | None = None
    landmarks_dropped: int = 0

    def __len__(self) -> int:
        return int(self.landmarks.shape[0])

    def nearest(self, limit: int) -> SensorStep:
        """The step with only the ``limit`` nearest landmark observations (ties keep scan
        order); ``landmarks_dropped`` counts the others. ``self`` if none is dropped."""
        n = len(self)
        if n <= limit:
            return self
        order = np.argsort(self.landmarks[:, 0], kind="stable")[:limit]
        ids = None if self.landmark_ids is None else self.landmark_ids[order]
        return replace(self, landmarks=self.landmarks[order], landmark_ids=ids,
                       landmarks_dropped=self.landmarks_dropped + n - limit)


def fill_sensor_observation(step: SensorStep, max_landmarks: int,
                            max_landmark_range: float) -> dict[str, np.ndarray]:
    """The sensor observation (:func:`acslam_gym.envs.spaces.sensor_observation_space`) of
    ``step``: ``scan`` and ``odometry`` as float32, the first ``max_landmarks`` landmark rows
    (range clipped to ``[0, max_landmark_range]``, the space's bound) zero-padded, and their
    mask. Raises ``ValueError`` if ``step`` holds more than ``max_landmarks`` observations
    (call :meth:`SensorStep.nearest` first)."""
    n = len(step)
    if n > max_landmarks:
        raise ValueError(f"the step holds {n} landmark observations, the observation has room "
                         f"for {max_landmarks}; call SensorStep.nearest({max_landmarks}) first")
    landmarks = np.zeros((max_landmarks, 2), dtype=np.float32)
    mask = np.zeros(max_landmarks, dtype=np.int8)
    if n:
        landmarks[:n] = step.landmarks
        np.minimum(landmarks[:n, 0], max_landmark_range, out=landmarks[:n, 0])  # ranges >= 0
        mask[:n] = 1
    return {
        "scan": step.scan.astype(np.float32),
        "odometry": step.odometry.astype(np.float32),
        "landmarks": landmarks,
        "landmark_mask": mask,
    }
