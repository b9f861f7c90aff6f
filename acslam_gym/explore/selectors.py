"""Goal selectors for :class:`~acslam_gym.explore.controller.ExplorerCore`.

A selector is any callable ``selector(choice: GoalChoice) -> int`` returning the index of
the chosen candidate (:class:`~acslam_gym.explore.controller.GoalChoice` rows, nearest
first). The learned policies choose through ``ACSLAMFrontierChoice-v0``, which hands the
same :class:`GoalChoice` to the agent as its observation.

* :func:`nearest_selector`: candidate 0, the nearest frontier (along the planned path with
  ``use_planner``): the scripted explorer's rule;
* :func:`straight_line_selector`: the paper's rule read literally (Section 5): the nearest
  frontier by straight-line distance, even with a planner;
* :class:`RandomSelector`: uniformly among the candidates (seeded Generator);
* :class:`GreedyGainSelector`: the most unknown area of the planner's grid around the
  frontier per metre of path.
"""

from __future__ import annotations

import math

import numpy as np

from .controller import GoalChoice, nearest_selector

__all__ = [
    "GreedyGainSelector",
    "RandomSelector",
    "nearest_selector",
    "straight_line_selector",
]


def straight_line_selector(choice: GoalChoice) -> int:
    """The nearest candidate by straight-line distance (Section 5); ties keep the order."""
    return int(np.argmin(choice.distances))


class RandomSelector:
    """A uniformly random candidate, drawn from ``rng`` (a Generator or a seed)."""

    def __init__(self, rng: np.random.Generator | int | None = None) -> None:
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)

    def __call__(self, choice: GoalChoice) -> int:
        return int(self.rng.integers(len(choice)))


class GreedyGainSelector:
    """The candidate with the most unknown area within ``radius`` (m) per metre of path.

    Unknown = neither known free nor a wall hit in the planner's grid (``use_planner``; without
    it every cell outside the grid counts as unknown). Cost: the planned path cost, the
    straight distance for candidates without a path, at least ``min_distance``. Ties go
    to the nearer candidate.
    """

    def __init__(self, radius: float = 1.0, min_distance: float = 0.25) -> None:
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be > 0 m, got {radius!r}")
        if not (math.isfinite(min_distance) and min_distance > 0):
            raise ValueError(f"min_distance must be > 0 m, got {min_distance!r}")
        self.radius = float(radius)
        self.min_distance = float(min_distance)

    def gains(self, choice: GoalChoice) -> np.ndarray:
        """(N,) unknown area (m^2) within ``radius`` of each candidate."""
        planner = choice.planner
        n = len(choice)
        if planner is None or planner.n_scans == 0:
            return np.full(n, math.pi * self.radius**2)
        h = planner.resolution
        k = int(math.ceil(self.radius / h))
        oy, ox = np.mgrid[-k : k + 1, -k : k + 1]
        disc = np.hypot(ox, oy) * h <= self.radius
        ox, oy = ox[disc], oy[disc]
        known = planner.known | planner.walls
        ny, nx = known.shape
        c = np.floor((choice.frontiers - planner.origin) / h).astype(np.int64)
        ix = c[:, 0, None] + ox[None, :]
        iy = c[:, 1, None] + oy[None, :]
        inside = (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
        unknown = np.ones(ix.shape, dtype=bool)
        unknown[inside] = ~known[iy[inside], ix[inside]]
        return unknown.sum(axis=1) * h * h

    def __call__(self, choice: GoalChoice) -> int:
        cost = np.where(choice.reachable, choice.path_distances, choice.distances)
        score = self.gains(choice) / np.maximum(cost, self.min_distance)
        return int(np.argmax(score))  # the first maximum: the nearer candidate
