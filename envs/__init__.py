"""Gymnasium environments, wrappers and backends (simulated and real) of acslam-gym.

The public classes are re-exported here and imported on first use (PEP 562), so importing
one sub-module (``acslam_gym.envs.real.arcos``, say) does not pull in the others.
"""

from __future__ import annotations

from acslam_gym._lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "ACSLAMSensorsEnv": "sensors_env",
    "NOISE_PRESETS": "sensors_env",
    "ACSLAMExploreEnv": "explore",
    "make_explore_env": "explore",
    "SLAMLayer": "slam_wrapper",
    "SLAMObservation": "slam_wrapper",
    "FILTER_NAMES": "slam_wrapper",
    "ACSLAMFrontierChoiceEnv": "frontier_choice",
    "MaskedDiscrete": "frontier_choice",
    "ProceduralMapSeeds": "frontier_choice",
    "record_tour": "recording",
    "KeyboardTeleop": "teleop",
    "run_viewer": "teleop",
    "ACSLAMRealSensorsEnv": "real.env",
    "ACSLAMExploreRealEnv": "real.env",
    "make_real_env": "real.env",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
