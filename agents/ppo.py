"""Learned exploration policies: MaskablePPO over frontier choice, PPO on (v, omega).

This module imports torch, stable-baselines3 and sb3-contrib (the ``rl`` extra); nothing
else in ``acslam_gym``, ``envs`` or ``agents`` imports it.

* :class:`FrontierSlotExtractor` / :class:`SlotScoringPolicy`: the policy network of the
  frontier-choice agent. One small MLP, shared by all slots, scores every frontier slot
  from the slot's own features, its rank and a global context (coverage, map summary,
  budget, pose); the scores are the logits of the ``Discrete(K)`` action, so the policy
  learns from few samples. The value head reads the masked mean of the slot embeddings
  and the context.
* :func:`make_frontier_env`, :func:`make_lowlevel_env`: the training / evaluation envs on
  procedural maps from a seed range (``acslam_gym.envs.frontier_choice.TRAIN_MAP_SEEDS`` etc.).
* :class:`MaskablePPOFrontierPolicy`, :class:`LowLevelPPOPolicy`: trained models behind
  the policy interface of :mod:`acslam_gym.agents.baselines` (``reset``, ``act``, ``predict``).
* :data:`SHIPPED_FRONTIER_MODEL`: the model shipped in ``agents/models/``.
"""

from __future__ import annotations

import logging
import pickle
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from acslam_gym.envs.frontier_choice import FRONTIER_FEATURES, ProceduralMapSeeds
from gymnasium import spaces
from numpy.typing import NDArray
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3 import PPO
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

import acslam_gym  # noqa: F401  (registers the env ids)

from .policy import Policy

logger = logging.getLogger(__name__)

#: The model shipped with the package (see ``agents/models/README.md``).
MODELS_DIR = Path(__file__).resolve().parent / "models"
SHIPPED_FRONTIER_MODEL = MODELS_DIR / "frontier_maskable_ppo.zip"
#: Optional low-level model and its observation normaliser, if shipped / trained.
SHIPPED_LOWLEVEL_MODEL = MODELS_DIR / "lowlevel_ppo.zip"

ALGOS = ("maskable-ppo", "ppo-lowlevel")
FRONTIER_ENV_ID = "ACSLAMFrontierChoice-v0"
LOWLEVEL_ENV_ID = "ACSLAMExplore-v0"

#: Per-feature scale of ``obs["frontiers"]`` columns inside the network (metres / 5 m,
#: bearings / pi, the rest as they are).
_LENGTH_SCALE = 5.0
_FEATURE_SCALE = {
    "x_r": 1 / _LENGTH_SCALE,
    "y_r": 1 / _LENGTH_SCALE,
    "distance": 1 / _LENGTH_SCALE,
    "bearing": 1 / np.pi,
    "age": 1.0,
    "gain": 1.0,
    "path_distance": 1 / _LENGTH_SCALE,
    "reachable": 1.0,
}


# ---------------------------------------------------------------------- network
class FrontierSlotExtractor(BaseFeaturesExtractor):
    """Per-slot scores and value features for the ``ACSLAMFrontierChoice-v0`` observation.

    Each slot is scored by one shared MLP from: the slot's features (scaled), its rank in
    the env's order (one-hot: slot 0 is the nearest frontier, the paper's choice), its
    path distance minus the smallest one of the valid slots, and the global context
    (coverage, map summary, budget used, pose). Output (features_dim = K + hidden +
    context): ``[score_0 .. score_{K-1}, masked mean of the slot embeddings, context]``;
    :class:`SlotScoringPolicy` uses the first ``K`` entries as the action logits and the
    rest (and the scores) for the value. Masked slots do not affect the valid slots'
    scores or the value.

    Args:
        observation_space: the env's ``Dict`` space.
        hidden: width of the slot MLP (two tanh layers).
    """

    def __init__(self, observation_space: spaces.Dict, hidden: int = 64) -> None:
        front = observation_space["frontiers"]
        k, f = front.shape
        if f != len(FRONTIER_FEATURES):
            raise ValueError(
                f"frontiers must have {len(FRONTIER_FEATURES)} columns {FRONTIER_FEATURES}, "
                f"got shape {front.shape}"
            )
        n_ctx = 1 + observation_space["map_summary"].shape[0] + 1 + 4
        super().__init__(observation_space, features_dim=k + hidden + n_ctx)
        self.n_slots = k
        self.register_buffer(
            "scale",
            torch.tensor([_FEATURE_SCALE[name] for name in FRONTIER_FEATURES], dtype=torch.float32),
        )
        self.register_buffer("rank", torch.eye(k, dtype=torch.float32))
        self._path_col = FRONTIER_FEATURES.index("path_distance")
        self.slot_net = nn.Sequential(
            nn.Linear(f + k + 1 + n_ctx, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh()
        )
        self.score = nn.Linear(hidden, 1)

    def context(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        pose = obs["est_pose"]
        return torch.cat(
            [
                obs["coverage"],
                obs["map_summary"],
                obs["budget_used"],
                pose[:, :2] / 10.0,
                torch.cos(pose[:, 2:3]),
                torch.sin(pose[:, 2:3]),
            ],
            dim=1,
        )

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        ctx = self.context(obs)
        mask = obs["frontier_mask"].float()
        slots = obs["frontiers"] * self.scale
        pd = slots[..., self._path_col]
        nearest = torch.where(mask > 0, pd, torch.full_like(pd, 1e6)).min(dim=1).values
        rel = ((pd - nearest[:, None]) * mask)[..., None]
        b = slots.shape[0]
        x = torch.cat(
            [
                slots,
                self.rank.expand(b, -1, -1),
                rel,
                ctx[:, None, :].expand(-1, self.n_slots, -1),
            ],
            dim=2,
        )
        h = self.slot_net(x)  # (B, K, H)
        scores = self.score(h).squeeze(-1)  # (B, K)
        w = mask / mask.sum(dim=1, keepdim=True).clamp(min=1.0)
        pooled = (h * w[..., None]).sum(dim=1)
        return torch.cat([scores, pooled, ctx], dim=1)


class _FirstK(nn.Module):
    """The action head of :class:`SlotScoringPolicy`: the first ``k`` features as logits."""

    def __init__(self, k: int) -> None:
        super().__init__()
        self.k = k

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return latent[:, : self.k]


class SlotScoringPolicy(MaskableActorCriticPolicy):
    """MaskablePPO policy whose logits are the per-slot scores of :class:`FrontierSlotExtractor`.

    ``net_arch`` defaults to ``dict(pi=[], vf=[64])``: the actor is the extractor's score
    head alone; the critic has one hidden layer on top of the extractor's output.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("net_arch", {"pi": [], "vf": [64]})
        kwargs.setdefault("features_extractor_class", FrontierSlotExtractor)
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Callable[[float], float]) -> None:
        super()._build(lr_schedule)
        self.action_net = _FirstK(int(self.action_space.n))
        # small initial scores: a near-uniform initial policy (SB3 uses gain 0.01 likewise)
        nn.init.orthogonal_(self.features_extractor.score.weight, gain=0.01)
        nn.init.zeros_(self.features_extractor.score.bias)
        self.optimizer = self.optimizer_class(
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )


# ---------------------------------------------------------------------- envs
def make_frontier_env(
    seed_range: tuple[int, int],
    mode: str = "random",
    monitor: bool = True,
    **env_kwargs: Any,
) -> gym.Env:
    """``ACSLAMFrontierChoice-v0`` on procedural maps drawn from ``seed_range``."""
    env = gym.make(FRONTIER_ENV_ID, map="procedural", **env_kwargs)
    env = ProceduralMapSeeds(env, *seed_range, mode=mode)
    return Monitor(env) if monitor else env


def make_lowlevel_env(
    seed_range: tuple[int, int],
    mode: str = "random",
    monitor: bool = True,
    **env_kwargs: Any,
) -> gym.Env:
    """``ACSLAMExplore-v0`` on procedural maps drawn from ``seed_range``."""
    env = gym.make(LOWLEVEL_ENV_ID, map="procedural", **env_kwargs)
    env = ProceduralMapSeeds(env, *seed_range, mode=mode)
    return Monitor(env) if monitor else env


# ---------------------------------------------------------------------- policies
def _as_path(path: str | Path) -> Path:
    p = Path(path)
    if not p.exists() and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    if not p.exists():
        raise ValueError(f"model file {str(path)!r} does not exist")
    return p


class MaskablePPOFrontierPolicy(Policy):
    """A trained MaskablePPO frontier-choice model behind the baselines' interface.

    ``predict`` passes ``obs["frontier_mask"]`` as the action mask, so it never picks an
    empty slot; ``deterministic=True`` (default) takes the most probable slot.
    """

    name = "maskable_ppo"

    def __init__(self, path: str | Path = SHIPPED_FRONTIER_MODEL, device: str = "cpu") -> None:
        self.path = _as_path(path)
        self.model = MaskablePPO.load(self.path, device=device)

    def reset(self) -> None:
        """Start a new episode (the policy is feed-forward)."""

    def act(self, observation: Mapping[str, Any], deterministic: bool = True) -> NDArray:
        mask = np.asarray(observation["frontier_mask"]).astype(bool)
        action, _ = self.model.predict(
            dict(observation), action_masks=mask, deterministic=deterministic
        )
        return np.asarray(action, dtype=np.int64)


class LowLevelPPOPolicy(Policy):
    """A trained PPO model on ``ACSLAMExplore-v0`` (normalised (v, omega) actions).

    If a ``<model>.vecnormalize.pkl`` file sits next to the model (written by
    ``scripts/train_ppo.py``), its observation statistics normalise the observations as
    during training.
    """

    name = "ppo_lowlevel"

    def __init__(self, path: str | Path = SHIPPED_LOWLEVEL_MODEL, device: str = "cpu") -> None:
        self.path = _as_path(path)
        self.model = PPO.load(self.path, device=device)
        self.obs_rms = None
        self.clip_obs = 10.0
        self.epsilon = 1e-8
        stats = vecnormalize_path(self.path)
        if stats.exists():
            with open(stats, "rb") as f:
                vn = pickle.load(f)
            self.obs_rms = vn.obs_rms
            self.clip_obs = float(vn.clip_obs)
            self.epsilon = float(vn.epsilon)
            self.norm_keys = list(vn.norm_obs_keys) if vn.norm_obs_keys else list(vn.obs_rms)
        self.done = False

    def reset(self) -> None:
        self.done = False

    def _normalise(self, obs: Mapping[str, Any]) -> dict[str, NDArray]:
        out = {k: np.asarray(v) for k, v in obs.items()}
        if self.obs_rms is None:
            return out
        for key in self.norm_keys:
            rms = self.obs_rms[key]
            x = out[key].astype(np.float32)
            out[key] = np.clip(
                (x - rms.mean) / np.sqrt(rms.var + self.epsilon), -self.clip_obs, self.clip_obs
            ).astype(np.float32)
        return out

    def act(self, observation: Mapping[str, Any], deterministic: bool = True) -> NDArray:
        action, _ = self.model.predict(self._normalise(observation), deterministic=deterministic)
        return np.asarray(action, dtype=np.float32)


def vecnormalize_path(model_path: str | Path) -> Path:
    """Where the observation normaliser of a low-level model is stored."""
    p = Path(model_path)
    return p.with_name(p.stem + ".vecnormalize.pkl")


def load_shipped_frontier_policy() -> MaskablePPOFrontierPolicy:
    """The shipped frontier-choice model (``agents/models/frontier_maskable_ppo.zip``)."""
    if not SHIPPED_FRONTIER_MODEL.exists():
        raise ValueError(
            f"the shipped model {SHIPPED_FRONTIER_MODEL} is missing; train one with "
            "python -m acslam_gym.scripts.train_ppo (see agents/models/README.md)"
        )
    return MaskablePPOFrontierPolicy(SHIPPED_FRONTIER_MODEL)
