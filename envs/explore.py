"""``ACSLAMExplore-v0``: the sensor env seen through the SLAM observation layer."""

from __future__ import annotations

from typing import Any

from acslam_gym.slam import SLAMParams

from .sensors_env import ACSLAMSensorsEnv
from .slam_wrapper import SLAMObservation


def make_explore_env(
    filter: str = "acslam",
    slam_params: SLAMParams | None = None,
    known_correspondence: bool = False,
    max_map_landmarks: int = 64,
    estimate: str = "best",
    **sensor_kwargs: Any,
) -> SLAMObservation:
    """Build ``ACSLAMExplore-v0``: :class:`ACSLAMSensorsEnv` (``**sensor_kwargs``) wrapped in
    :class:`SLAMObservation` running ``filter``.

    ## Description
    The robot of ``ACSLAMSensors-v0`` seen through a FastSLAM-family filter (ACSLAM by
    default): every step the filter consumes the step's odometry increment and landmark
    observations, and the observation gains its estimate. An agent explores with what the
    robot knows (the estimate); the truth stays in ``info`` for scoring.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: normalised ``(v, omega)`` (0.4 m/s, 1.5 rad/s), as in
    ``ACSLAMSensors-v0``.

    ## Observation Space
    The sensor env's keys (``scan``, ``odometry``, ``landmarks``, ``landmark_mask``) plus
    ``est_pose`` (3,), ``est_landmarks`` (K, 2) with ``est_landmarks_mask`` (K,) int8 (the
    best particle's map, nearest first) and ``n_particles`` (1,); all finite ``Box`` es.

    ## Rewards
    Newly seen free area (m^2) minus the collision penalty, as in ``ACSLAMSensors-v0``.

    ## Starting State
    The map's start pose; the filter starts there with an empty map.

    ## Episode End
    ``terminated`` at the coverage threshold; ``truncated`` after 5000 steps (``gym.make``).

    ## Arguments
    ``filter`` (``"acslam"``, ``"fastslam1"``, ``"fastslam2"``, ``"ceslam"``),
    ``slam_params`` (``SLAMParams``; default the paper preset with the laser's range and
    field of view, noise-free when the sensors are), ``known_correspondence`` (use the
    simulator's landmark ids), ``max_map_landmarks`` (K, 64), ``estimate`` (``"best"`` or
    ``"mean"``), and the sensor env's arguments (``map``, ``noise``, ``max_landmarks``,
    ``coverage_threshold``, ``collision_penalty``, ``world_config``, ``render_mode``).
    The raw sensor env without SLAM is ``gym.make("ACSLAMSensors-v0")``, or
    ``env.unwrapped`` of this one.

    ## Version History
    * v0: initial release.
    """
    return SLAMObservation(
        ACSLAMSensorsEnv(**sensor_kwargs),
        filter=filter,
        params=slam_params,
        max_map_landmarks=max_map_landmarks,
        known_correspondence=known_correspondence,
        estimate=estimate,
    )
