"""Scripted frontier-choice policies for ``ACSLAMFrontierChoice-v0`` (numpy only).

All share the SB3 policy interface: ``predict(observation, state=None, episode_start=None,
deterministic=True) -> (action, state)``, plus ``reset()`` and ``act(observation)``. They
read only the observation (what the robot knows) and accept a single observation (a dict
of arrays, e.g. ``obs["frontier_mask"]`` of shape (K,)) or a batch from a VecEnv
(shape (n_envs, K)); the action is then a scalar ``int64`` array or an (n_envs,) array.

* :class:`NearestFrontierPolicy`: the paper's rule (Section 5): the nearest kept frontier,
  which is slot 0 of the env's order. On the low-level ``ACSLAMExplore-v0`` the same rule
  is :class:`acslam_gym.agents.explorer.FrontierExplorer`.
* :class:`RandomFrontierPolicy`: a uniformly random valid slot, from a seeded Generator.
* :class:`GreedyGainPolicy`: the classic utility rule of frontier exploration: the
  frontier maximising the estimated information gain per distance,
  ``gain_m2 / max(path_distance, min_distance)``, where ``gain_m2`` is the unseen area of
  the estimated map within ``gain_radius`` of the frontier (the ``gain`` feature times the
  disc's area) and ``path_distance`` the planned path length to it (the straight distance
  when there is no path).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .policy import Policy

#: Column indices of ``obs["frontiers"]`` (see
#: ``acslam_gym.envs.frontier_choice.FRONTIER_FEATURES``).
DISTANCE, GAIN, PATH_DISTANCE = 2, 5, 6


def _batch(observation: Mapping[str, Any]) -> tuple[NDArray[np.bool_], NDArray, bool]:
    """Return ``(mask (n, K) bool, features (n, K, F), single)`` from an observation."""
    if "frontier_mask" not in observation or "frontiers" not in observation:
        raise ValueError(
            "observation must hold 'frontier_mask' and 'frontiers' (an observation of "
            f"ACSLAMFrontierChoice-v0), got keys {sorted(observation)}"
        )
    mask = np.asarray(observation["frontier_mask"])
    feats = np.asarray(observation["frontiers"], dtype=np.float64)
    single = mask.ndim == 1
    if single:
        mask, feats = mask[None], feats[None]
    if mask.ndim != 2 or feats.ndim != 3 or feats.shape[:2] != mask.shape:
        raise ValueError(
            f"frontier_mask (K,) / (n, K) and frontiers (K, F) / (n, K, F) do not match: "
            f"shapes {np.shape(observation['frontier_mask'])} and "
            f"{np.shape(observation['frontiers'])}"
        )
    mask = mask.astype(bool)
    empty = ~mask.any(axis=1)
    if np.any(empty):
        raise ValueError(
            f"frontier_mask is all zero in row(s) {np.flatnonzero(empty).tolist()}: no valid "
            "slot (an episode without frontiers has ended; reset the env)"
        )
    return mask, feats, single


def _out(actions: NDArray[np.int64], single: bool) -> NDArray[np.int64]:
    return np.asarray(actions[0] if single else actions, dtype=np.int64)


class FrontierPolicy(Policy):
    """Base class: the SB3 interface on top of :meth:`choose` (batched)."""

    name = "frontier_policy"

    def reset(self) -> None:
        """Start a new episode (the scripted rules keep no state)."""

    def choose(self, mask: NDArray[np.bool_], features: NDArray[np.float64]) -> NDArray[np.int64]:
        """(n,) slots for a batch: ``mask`` (n, K) bool, ``features`` (n, K, F)."""
        raise NotImplementedError

    def act(self, observation: Mapping[str, Any], deterministic: bool = True) -> NDArray[np.int64]:
        """The slot(s) for one observation (or a VecEnv batch); the rules are fixed, so
        ``deterministic`` changes nothing."""
        mask, feats, single = _batch(observation)
        return _out(self.choose(mask, feats), single)


class NearestFrontierPolicy(FrontierPolicy):
    """The paper's rule: the nearest kept frontier (slot 0: the env orders by distance)."""

    name = "nearest"

    def choose(self, mask: NDArray[np.bool_], features: NDArray[np.float64]) -> NDArray[np.int64]:
        return np.argmax(mask, axis=1).astype(np.int64)


class RandomFrontierPolicy(FrontierPolicy):
    """A uniformly random valid slot. Deterministic given ``seed`` / ``rng``.

    ``reset(seed)`` re-seeds (used by benchmarks to pair runs); ``deterministic`` is
    ignored: this policy is random by definition.
    """

    name = "random"

    def __init__(self, seed: int | None = 0, rng: np.random.Generator | None = None) -> None:
        self._seed = seed
        self.rng = rng if rng is not None else np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def choose(self, mask: NDArray[np.bool_], features: NDArray[np.float64]) -> NDArray[np.int64]:
        out = np.zeros(mask.shape[0], dtype=np.int64)
        for i, row in enumerate(mask):
            valid = np.flatnonzero(row)
            out[i] = valid[int(self.rng.integers(valid.size))]
        return out


class GreedyGainPolicy(FrontierPolicy):
    """Information gain per distance: ``argmax gain_m2 / max(path_distance, min_distance)``.

    Args:
        gain_radius: radius (m) of the gain disc the env uses (``gain_radius`` of
            ``ACSLAMFrontierChoice-v0``, default the LRF range 1.10 m); it only scales the
            utility, so the choice does not depend on it.
        min_distance: distances below this (m) count as this, so a frontier next to the
            robot does not get an infinite utility. Default 0.1 m.

    Ties go to the lower slot (the nearer frontier).
    """

    name = "greedy_gain"

    def __init__(self, gain_radius: float = 1.10, min_distance: float = 0.1) -> None:
        for name, v in (("gain_radius", gain_radius), ("min_distance", min_distance)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number of metres, got {v!r}")
        self.gain_area = math.pi * float(gain_radius) ** 2
        self.min_distance = float(min_distance)

    def utility(self, mask: NDArray[np.bool_], features: NDArray[np.float64]) -> NDArray:
        """(n, K) ``gain_m2 / path_distance`` (m^2 per m), -inf for masked slots."""
        gain = features[..., GAIN] * self.gain_area
        dist = np.maximum(features[..., PATH_DISTANCE], self.min_distance)
        return np.where(mask, gain / dist, -np.inf)

    def choose(self, mask: NDArray[np.bool_], features: NDArray[np.float64]) -> NDArray[np.int64]:
        return np.argmax(self.utility(mask, features), axis=1).astype(np.int64)


#: Scripted frontier-choice policies by name.
BASELINES: dict[str, type[FrontierPolicy]] = {
    NearestFrontierPolicy.name: NearestFrontierPolicy,
    RandomFrontierPolicy.name: RandomFrontierPolicy,
    GreedyGainPolicy.name: GreedyGainPolicy,
}


def make_baseline(name: str, **kwargs: Any) -> FrontierPolicy:
    """Build a scripted frontier-choice policy by name (``nearest``, ``random``,
    ``greedy_gain``)."""
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; expected one of {sorted(BASELINES)}")
    return BASELINES[name](**kwargs)
