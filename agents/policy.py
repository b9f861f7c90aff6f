"""The policy interface every agent of this package follows."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from numpy.typing import ArrayLike, NDArray


class Policy:
    """``reset()`` at an episode start, ``act(observation)`` per step, and the
    Stable-Baselines3-style ``predict`` on top of ``act``, so benchmarks treat scripted and
    learned policies alike."""

    def reset(self) -> None:
        """Start a new episode (stateless policies keep nothing)."""

    def act(self, observation: Mapping[str, Any], deterministic: bool = True) -> NDArray:
        """The action for one observation."""
        raise NotImplementedError

    def predict(
        self,
        observation: Mapping[str, Any],
        state: Any = None,
        episode_start: ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray, Any]:
        """SB3-style ``predict``: ``(action, state)``; ``state`` is passed through."""
        return self.act(observation, deterministic=deterministic), state
