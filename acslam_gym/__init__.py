"""acslam-gym core: world, robot, sensors, maps, SLAM filters, exploration, metrics.

Importing this package registers the environment ids with Gymnasium (string entry
points only: no env code is imported here).
"""

from __future__ import annotations

__version__ = "0.1.0"

#: env id -> (entry point, max_episode_steps, extra register() kwargs)
ENV_IDS: dict[str, tuple[str, int | None, dict]] = {
    "ACSLAMSensors-v0": ("acslam_gym.envs.sensors_env:ACSLAMSensorsEnv", 5000, {}),
    "ACSLAMExplore-v0": ("acslam_gym.envs.explore:ACSLAMExploreEnv", 5000, {}),
    "ACSLAMFrontierChoice-v0": ("acslam_gym.envs.frontier_choice:ACSLAMFrontierChoiceEnv", 200, {}),
    "ACSLAMExploreReal-v0": (
        "acslam_gym.envs.real.env:make_real_env", None, {"nondeterministic": True}
    ),
}


def register_envs() -> None:
    """Register every env id with Gymnasium; safe to call more than once."""
    from gymnasium.envs.registration import register, registry

    for env_id, (entry_point, max_steps, extra) in ENV_IDS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point=entry_point, max_episode_steps=max_steps, **extra)


register_envs()
