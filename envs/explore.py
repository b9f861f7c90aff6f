"""``ACSLAMExplore-v0``: the sensor env seen through the SLAM observation layer."""

from __future__ import annotations

from .sensors_env import ACSLAMSensorsEnv


def make_explore_env(**kwargs) -> ACSLAMSensorsEnv:
    """Build ``ACSLAMExplore-v0`` (the SLAM wrapper is added by the SLAM layer)."""
    return ACSLAMSensorsEnv(**kwargs)
