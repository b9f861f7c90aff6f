"""Policies for the acslam-gym envs: the scripted explorer, baselines, learned agents.

The public classes are re-exported here and imported on first use (PEP 562): the learned
agents (``acslam_gym.agents.ppo``) need the ``rl`` extra (torch, SB3), the others do not.
"""

from __future__ import annotations

from acslam_gym._lazy import lazy_exports

_EXPORTS: dict[str, str] = {
    "Policy": "policy",
    "FrontierExplorer": "explorer",
    "EpisodeResult": "explorer",
    "run_episode": "explorer",
    "FrontierPolicy": "baselines",
    "NearestFrontierPolicy": "baselines",
    "RandomFrontierPolicy": "baselines",
    "GreedyGainPolicy": "baselines",
    "make_baseline": "baselines",
    "ReactiveWanderer": "reactive",
    "MaskablePPOFrontierPolicy": "ppo",
    "LowLevelPPOPolicy": "ppo",
    "load_shipped_frontier_policy": "ppo",
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
