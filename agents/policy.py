"""The policy interface every agent of this package follows."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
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
        """SB3-style ``predict``: ``(action, state)``; ``state`` is passed through.

        A true ``episode_start`` (a bool, or an array with any element true) calls
        :meth:`reset` first, as a recurrent SB3 policy would start over; a stateless
        policy's ``reset`` does nothing.
        """
        if episode_start is not None and bool(np.any(np.asarray(episode_start))):
            self.reset()
        return self.act(observation, deterministic=deterministic), state
