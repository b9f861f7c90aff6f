"""A reactive "drive and turn away" wanderer: the simplest scripted baseline."""

from __future__ import annotations

from typing import Any

import numpy as np

from .policy import Policy


class ReactiveWanderer(Policy):
    """Drive forward; when the scan shows an obstacle ahead, turn towards the freer side.

    Reads only ``observation["scan"]``; works with every env of this package whose action is
    normalised (v, omega). Deterministic given its ``rng``.
    """

    def __init__(
        self,
        beam_angles: np.ndarray,
        safe_distance: float = 0.45,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.angles = np.asarray(beam_angles, dtype=np.float64)
        self.safe = float(safe_distance)
        self.rng = rng or np.random.default_rng(0)
        self._turn = 0.0
        self.done = False

    def reset(self) -> None:
        self._turn = 0.0
        self.done = False

    def act(self, observation: dict[str, Any], deterministic: bool = True) -> np.ndarray:
        scan = np.asarray(observation["scan"], dtype=np.float64)
        front = np.abs(self.angles) < np.deg2rad(35)
        # distance to the nearest obstacle ahead, measured along the heading's normal
        ahead = np.min(scan[front])
        if ahead < self.safe:
            if self._turn == 0.0:
                left = np.mean(scan[self.angles > 0])
                right = np.mean(scan[self.angles < 0])
                self._turn = 1.0 if left >= right else -1.0
            return np.array([0.0, self._turn], dtype=np.float32)
        self._turn = 0.0
        wobble = float(self.rng.uniform(-0.3, 0.3))
        return np.array([1.0, wobble], dtype=np.float32)
