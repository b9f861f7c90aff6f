"""acslam-gym core: world, robot, sensors, maps, SLAM filters, exploration, metrics.

Importing this package registers the environment ids with Gymnasium (string entry
points only: no env code is imported here): at once if gymnasium is already imported,
else the moment it is. Importing the package itself imports neither gymnasium nor numpy,
so the ``acslam`` command answers ``--help`` at once.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from typing import Any

__version__ = "0.1.0"

#: env id -> (entry point, the env's own default step limit (its ``max_steps`` argument),
#: extra register() kwargs)
ENV_IDS: dict[str, tuple[str, int | None, dict]] = {
    "ACSLAMSensors-v0": ("acslam_gym.envs.sensors_env:ACSLAMSensorsEnv", 5000, {}),
    "ACSLAMExplore-v0": ("acslam_gym.envs.explore:ACSLAMExploreEnv", 5000, {}),
    "ACSLAMFrontierChoice-v0": ("acslam_gym.envs.frontier_choice:ACSLAMFrontierChoiceEnv", 200, {}),
    "ACSLAMExploreReal-v0": (
        "acslam_gym.envs.real.env:make_real_env", None, {"nondeterministic": True}
    ),
}


def register_envs() -> None:
    """Register every env id with Gymnasium; safe to call more than once.

    ``gym.make(id)`` returns the env itself, no Gymnasium wrapper (so ``help(env)`` shows
    its card): each env truncates at its own ``max_steps`` argument (``ENV_IDS``), raises
    ``gymnasium.error.ResetNeeded`` on ``step()`` before ``reset()`` and checks its actions
    itself, which ``TimeLimit``, ``OrderEnforcing`` and ``PassiveEnvChecker`` would do.
    ``gym.make(id, max_episode_steps=N)`` still adds a ``TimeLimit(N)``.
    """
    from gymnasium.envs.registration import register, registry

    for env_id, (entry_point, _max_steps, extra) in ENV_IDS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point=entry_point, max_episode_steps=None,
                 order_enforce=False, disable_env_checker=True, **extra)


class _Loader(importlib.abc.Loader):
    """gymnasium's own loader, then :func:`register_envs` once the module has run."""

    def __init__(self, loader: Any) -> None:
        self._loader = loader

    def create_module(self, spec: Any) -> Any:
        return self._loader.create_module(spec)

    def exec_module(self, module: Any) -> None:
        self._loader.exec_module(module)
        register_envs()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._loader, name)


class _RegisterWhenGymnasiumLoads(importlib.abc.MetaPathFinder):
    """A one-shot import hook: finds gymnasium with the other finders and wraps its
    loader so that our ids are registered as soon as ``import gymnasium`` completes."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name != "gymnasium":
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader)
        return spec


if "gymnasium" in sys.modules:
    register_envs()
else:
    sys.meta_path.insert(0, _RegisterWhenGymnasiumLoads())
