"""The simulated laser range finder: vectorised ray casting against segments and circles.

The paper's LRF covers 180 degrees (0..180 deg of the scan, -90..+90 deg around the
heading) with 1.10 m range (110 px at 1 px = 1 cm, see PAPER-NOTES): that is the default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class LidarParams:
    """Laser range finder geometry and noise.

    Attributes:
        n_beams: number of beams, evenly spaced over ``fov`` including both ends.
        fov: field of view in radians, centred on the heading.
        max_range: maximum range in metres; a beam that hits nothing reports this value.
        range_noise_var: variance (m^2) of zero-mean Gaussian noise on each hit range.
            PAPER-NOTES: 0.1 px^2 = 1e-5 m^2. Noisy ranges are clipped to [0, max_range].
    """

    n_beams: int = 181
    fov: float = np.pi
    max_range: float = 1.10
    range_noise_var: float = 1e-5

    def __post_init__(self) -> None:
        if int(self.n_beams) != self.n_beams or self.n_beams < 2:
            raise ValueError(f"n_beams must be an integer >= 2, got {self.n_beams!r}")
        if not (0 < self.fov <= 2 * np.pi):
            raise ValueError(f"fov must be in (0, 2*pi] rad, got {self.fov!r}")
        if not (np.isfinite(self.max_range) and self.max_range > 0):
            raise ValueError(
                f"max_range must be a positive number of metres, got {self.max_range!r}"
            )
        if not (np.isfinite(self.range_noise_var) and self.range_noise_var >= 0):
            raise ValueError(f"range_noise_var must be >= 0, got {self.range_noise_var!r}")

    @classmethod
    def paper(cls) -> LidarParams:
        """The paper's simulated LRF: 181 beams over 180 degrees, 1.10 m, 1e-5 m^2 noise."""
        return cls()

    @classmethod
    def noiseless(cls, **kw: float) -> LidarParams:
        """The paper preset with zero range noise (Case II)."""
        return cls(range_noise_var=0.0, **kw)

    @property
    def angles(self) -> NDArray[np.float64]:
        """Beam angles in the robot frame (rad), from right (-fov/2) to left (+fov/2)."""
        return np.linspace(-self.fov / 2.0, self.fov / 2.0, int(self.n_beams))


def raycast(
    origin: NDArray[np.float64],
    directions: NDArray[np.float64],
    max_range: float,
    segments: NDArray[np.float64],
    circles: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Cast rays from ``origin`` along unit ``directions`` (B, 2).

    Args:
        origin: (2,) ray origin in the world frame.
        directions: (B, 2) unit vectors.
        max_range: rays longer than this report ``max_range``.
        segments: (N, 4) walls ``x0, y0, x1, y1``.
        circles: (K, 3) landmarks ``x, y, r``.

    Returns:
        ranges (B,), the index of the wall hit (-1 if none) and the index of the circle hit
        (-1 if none). At most one of the two indices is >= 0 per beam.
    """
    ox, oy = float(origin[0]), float(origin[1])
    b = directions.shape[0]
    # layout (n_shapes, B): the beam axis is contiguous, which numpy broadcasts fastest
    dx = directions[:, 0]
    dy = directions[:, 1]
    inf = np.inf
    best = np.full(b, inf)
    wall_id = np.full(b, -1, dtype=np.int64)
    circle_id = np.full(b, -1, dtype=np.int64)
    if len(segments):
        # cull: only segments whose distance to the origin is within range
        ax, ay = segments[:, 0] - ox, segments[:, 1] - oy
        ex, ey = segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1]
        len2 = ex * ex + ey * ey
        t = np.minimum(np.maximum(-(ax * ex + ay * ey) / np.where(len2 > 0, len2, 1.0), 0.0), 1.0)
        near = np.flatnonzero((ax + t * ex) ** 2 + (ay + t * ey) ** 2 <= max_range * max_range)
        if near.size:
            ax, ay = ax[near, None], ay[near, None]
            ex, ey = ex[near, None], ey[near, None]
            # o + t d = a + s e  ->  t = (q x e) / (d x e), s = (q x d) / (d x e), q = a - o
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = 1.0 / (ey * dx - ex * dy)  # (n, B); +-inf for parallel beams
                tr = (ax * ey - ay * ex) * inv
                s = (ax * dy - ay * dx) * inv
            np.putmask(tr, ~((s >= 0.0) & (s <= 1.0) & (tr >= 0.0)), inf)
            if near.size == 1:
                best = tr[0]
                wall_id[best < inf] = near[0]
            else:
                j = np.argmin(tr, axis=0)
                best = tr[j, np.arange(b)]
                wall_id = np.where(best < inf, near[j], -1)
    if len(circles):
        fx, fy = ox - circles[:, 0], oy - circles[:, 1]
        cr = circles[:, 2]
        f2 = fx * fx + fy * fy
        near = np.flatnonzero(f2 <= (max_range + cr) ** 2)
        if near.size:
            fx, fy = fx[near, None], fy[near, None]
            c = (f2[near] - cr[near] ** 2)[:, None]
            bb = fx * dx + fy * dy  # (n, B)
            disc = bb * bb - c
            tr = -bb - np.sqrt(np.maximum(disc, 0.0))
            np.putmask(tr, (disc < 0.0) | (tr < 0.0), inf)
            inside = c[:, 0] <= 0
            if np.any(inside):  # origin inside a circle: the ray hits at once
                tr[inside] = 0.0
            j = np.argmin(tr, axis=0) if near.size > 1 else np.zeros(b, dtype=np.int64)
            tc = tr[j, np.arange(b)]
            closer = tc < best
            best = np.where(closer, tc, best)
            circle_id[closer] = near[j[closer]]
            wall_id[closer] = -1
    none = best > max_range
    ranges = np.where(none, float(max_range), best)
    wall_id[none] = -1
    circle_id[none] = -1
    return ranges, wall_id, circle_id


def beam_directions(theta: float, angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit vectors (B, 2) of beams at robot-frame ``angles`` for a robot heading ``theta``."""
    a = theta + angles
    return np.column_stack([np.cos(a), np.sin(a)])


class Lidar:
    """A 2-D LRF that scans a static world of segments and circles."""

    def __init__(self, params: LidarParams | None = None) -> None:
        self.params = params or LidarParams()
        self.angles = self.params.angles
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)

    def scan(
        self,
        pose: NDArray[np.float64],
        segments: NDArray[np.float64],
        circles: NDArray[np.float64],
        rng: np.random.Generator | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        """Ranges (B,), wall ids and landmark ids seen from ``pose`` (x, y, theta).

        Range noise (if ``range_noise_var`` > 0) is drawn from ``rng``, on hits only.
        """
        c, s = np.cos(pose[2]), np.sin(pose[2])
        dirs = np.column_stack([c * self._cos - s * self._sin, s * self._cos + c * self._sin])
        ranges, wall_id, lm_id = raycast(pose[:2], dirs, self.params.max_range, segments, circles)
        var = self.params.range_noise_var
        if var > 0:
            if rng is None:
                raise ValueError("a noisy lidar (range_noise_var > 0) needs an rng")
            hit = ranges < self.params.max_range
            noise = rng.standard_normal(ranges.shape[0])
            noise *= np.sqrt(var)
            noisy = np.clip(ranges + noise, 0.0, self.params.max_range)
            ranges = np.where(hit, noisy, ranges)
        return ranges, wall_id, lm_id
