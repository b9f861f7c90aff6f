"""The map data model: walls as line segments, landmarks as circles, a start pose."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


class MapError(ValueError):
    """A map description or map file is broken or inconsistent."""


@dataclass(frozen=True)
class MapSpec:
    """A 2-D world: static walls (segments), circular landmarks and a start pose.

    Attributes:
        name: short identifier (``"case1"``, ``"sparse"``, a file stem, ...).
        size: (width, height) of the world in metres; the origin is the lower-left corner.
        walls: (N, 4) float64, each row ``x0, y0, x1, y1`` in metres (zero-thickness segments;
            thick obstacles are given by their outline).
        landmarks: (K, 3) float64, each row ``x, y, radius`` in metres.
        start_pose: default ``(x, y, theta)`` of the robot.
        free_space_hint: optional point known to be in the explorable free space (the
            coverage grid flood-fills from the start pose, or from this point if given).
    """

    name: str
    size: tuple[float, float]
    walls: NDArray[np.float64]
    landmarks: NDArray[np.float64]
    start_pose: tuple[float, float, float]
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        walls = (
            np.asarray(self.walls, dtype=np.float64).reshape(-1, 4)
            if np.size(self.walls)
            else np.zeros((0, 4))
        )
        lms = (
            np.asarray(self.landmarks, dtype=np.float64).reshape(-1, 3)
            if np.size(self.landmarks)
            else np.zeros((0, 3))
        )
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "landmarks", lms)
        object.__setattr__(self, "size", (float(self.size[0]), float(self.size[1])))
        object.__setattr__(self, "start_pose", tuple(float(v) for v in self.start_pose))
        self.validate()

    def validate(self) -> None:
        """Raise :class:`MapError` naming the problem if the map is inconsistent."""
        w, h = self.size
        if not (np.isfinite(w) and np.isfinite(h) and w > 0 and h > 0):
            raise MapError(f"map {self.name!r}: size must be positive and finite, got {self.size}")
        if not np.all(np.isfinite(self.walls)):
            raise MapError(f"map {self.name!r}: walls contain NaN or inf")
        if not np.all(np.isfinite(self.landmarks)):
            raise MapError(f"map {self.name!r}: landmarks contain NaN or inf")
        if len(self.landmarks) and np.any(self.landmarks[:, 2] <= 0):
            bad = self.landmarks[self.landmarks[:, 2] <= 0][0]
            raise MapError(f"map {self.name!r}: landmark radius must be > 0, got {bad.tolist()}")
        if len(self.start_pose) != 3 or not np.all(np.isfinite(self.start_pose)):
            raise MapError(
                f"map {self.name!r}: start_pose must be 3 finite numbers, got {self.start_pose}"
            )
        x, y = self.start_pose[:2]
        if not (0.0 <= x <= w and 0.0 <= y <= h):
            raise MapError(
                f"map {self.name!r}: start_pose {self.start_pose} lies outside the "
                f"{w} m x {h} m world"
            )

    @property
    def n_landmarks(self) -> int:
        return int(len(self.landmarks))


def box_walls(x0: float, y0: float, x1: float, y1: float) -> NDArray[np.float64]:
    """The four wall segments of an axis-aligned rectangle (its outline)."""
    return np.array(
        [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]], dtype=np.float64
    )
