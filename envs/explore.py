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

    The raw sensor env without SLAM is ``gym.make("ACSLAMSensors-v0")`` (same arguments as
    ``sensor_kwargs``), or ``env.unwrapped`` of this one.
    """
    return SLAMObservation(
        ACSLAMSensorsEnv(**sensor_kwargs),
        filter=filter,
        params=slam_params,
        max_map_landmarks=max_map_landmarks,
        known_correspondence=known_correspondence,
        estimate=estimate,
    )
