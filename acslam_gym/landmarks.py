"""Landmark extraction from a laser scan, as a real robot would do it.

The scan is split into clusters of consecutive hits, each cluster gets an algebraic (Kasa)
circle fit, and the circular ones become (range, bearing) observations of the landmark's
centre. Only a range array and its beam angles are read, so the same code runs on a real
LMS100 scan (NaN ranges are invalid readings) and on the simulator's.

:class:`LandmarkExtractor` precomputes the beam trigonometry of one scanner;
:func:`extract_landmarks` is the same computation for a one-off scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class ExtractorParams:
    """Clustering and circle-fit settings.

    Attributes:
        jump: a range step larger than ``jump + jump_rel * range`` between neighbouring beams
            starts a new cluster (m).
        jump_rel: the range-proportional part of the break threshold.
        min_points: clusters with fewer hits are ignored.
        radius: the landmarks' known radius (m), or None to use the fitted radius.
        radius_bounds: fitted radii outside these bounds (m) are not landmarks.
        max_residual: RMS distance (m) of the hits from the fitted circle above which a cluster
            is not circular (walls, corners).
        max_range_margin: hits within this distance of ``max_range`` count as no-hit.
    """

    jump: float = 0.05
    jump_rel: float = 0.05
    min_points: int = 3
    radius: float | None = None
    radius_bounds: tuple[float, float] = (0.02, 0.30)
    max_residual: float = 0.01
    max_range_margin: float = 1e-6


@dataclass(frozen=True)
class LandmarkObservations:
    """Extracted landmarks: range and bearing of each centre, robot frame."""

    ranges: NDArray[np.float64]
    bearings: NDArray[np.float64]
    radii: NDArray[np.float64]
    first_beam: NDArray[np.int64]
    last_beam: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def middle_beam(self) -> NDArray[np.int64]:
        return (self.first_beam + self.last_beam) // 2


_EMPTY_F = np.zeros(0)
_EMPTY_I = np.zeros(0, dtype=np.int64)
EMPTY = LandmarkObservations(_EMPTY_F, _EMPTY_F, _EMPTY_F, _EMPTY_I, _EMPTY_I)


#: ``np.add.reduceat(a, _WHOLE, axis=1)`` sums each row of ``a`` in order (``a.sum`` sums
#: pairwise, which rounds differently).
_WHOLE = np.zeros(1, dtype=np.intp)

#: Slack (m) on the chord bound that lets a cluster skip the circle fit.
_CHORD_SLACK = 1e-6


class LandmarkExtractor:
    """Landmark extraction for one scanner (fixed beam angles and max range).

    A scan costs a fixed couple of dozen numpy calls for the clustering, then about fifteen
    per cluster that can be a landmark: the per-cluster arithmetic runs on Python floats
    (the same IEEE operations as numpy's), and a cluster whose end points are too far apart
    to lie on an acceptable circle skips the fit altogether.
    """

    def __init__(
        self,
        angles: NDArray[np.float64],
        max_range: float,
        params: ExtractorParams | None = None,
    ) -> None:
        self.params = p = params or ExtractorParams()
        self.angles = np.asarray(angles, dtype=np.float64)
        if self.angles.ndim != 1:
            raise ValueError(f"angles must be a 1-D array, got shape {self.angles.shape}")
        self.max_range = float(max_range)
        self._cos_sin = np.stack([np.cos(self.angles), np.sin(self.angles)])  # (2, B)
        self._cos = self._cos_sin[0].tolist()
        self._sin = self._cos_sin[1].tolist()
        # valid hit: 0 < r < max_range - margin (NaN and +-inf compare False)
        self._limit = self.max_range - p.max_range_margin
        # every hit of an accepted cluster is within fit radius + sqrt(n) * max_residual of
        # the fitted centre, so its end points are at most twice that apart
        self._max_fit_radius = p.radius_bounds[1] if p.radius is None else float(p.radius)

    def extract(self, ranges: NDArray[np.float64]) -> LandmarkObservations:
        """Find the circular landmarks in one scan of ``ranges`` (B,)."""
        p = self.params
        r = np.asarray(ranges, dtype=np.float64)
        if r.shape != self.angles.shape:
            raise ValueError(
                "ranges and angles must be 1-D arrays of the same length, got "
                f"{r.shape} and {self.angles.shape}"
            )
        valid = r > 0.0
        valid &= r < self._limit
        # a cluster breaks where validity ends or the range jumps (NaN never continues one)
        rv = np.where(valid, r, np.nan)
        r0, r1 = rv[:-1], rv[1:]
        jump = np.subtract(r1, r0)
        np.abs(jump, out=jump)
        limit = np.minimum(r1, r0)
        limit *= p.jump_rel
        limit += p.jump
        brk = np.empty(r.shape[0] + 1, dtype=bool)  # brk[i]: beams i-1 and i are apart
        brk[0] = brk[-1] = True
        inner = brk[1:-1]
        np.less_equal(jump, limit, out=inner)
        np.logical_not(inner, out=inner)
        starts = (valid & brk[:-1]).nonzero()[0].tolist()
        ends = (valid & brk[1:]).nonzero()[0].tolist()
        fits: list[tuple[float, float, float]] = []
        first: list[int] = []
        last: list[int] = []
        last_beam = r.shape[0] - 1
        for s, e in zip(starts, ends, strict=True):
            # a post stands in front of its background: a neighbour beam that is valid and
            # nearer than the cluster's end means the cluster continues a nearer surface
            # (a wall seen at a grazing angle), not an isolated object
            if s > 0 and valid[s - 1] and r[s - 1] < r[s]:
                continue
            if e < last_beam and valid[e + 1] and r[e + 1] < r[e]:
                continue
            if e - s + 1 >= p.min_points and self._could_be_circle(r, s, e):
                fit = self._fit(r, s, e)
                if fit is not None:
                    fits.append(fit)
                    first.append(s)
                    last.append(e)
        if not fits:
            return EMPTY
        cx, cy, fit_r = np.array(fits).T
        return LandmarkObservations(
            ranges=np.hypot(cx, cy),
            bearings=np.arctan2(cy, cx),
            radii=fit_r.copy(),
            first_beam=np.array(first, dtype=np.int64),
            last_beam=np.array(last, dtype=np.int64),
        )

    def _could_be_circle(self, r: NDArray[np.float64], s: int, e: int) -> bool:
        """False if beams ``s..e`` cannot pass the radius and residual tests (chord bound)."""
        rs, re = float(r[s]), float(r[e])
        dx = rs * self._cos[s] - re * self._cos[e]
        dy = rs * self._sin[s] - re * self._sin[e]
        reach = self._max_fit_radius + math.sqrt(e - s + 1) * self.params.max_residual
        return math.hypot(dx, dy) <= 2.0 * reach + _CHORD_SLACK

    def _fit(self, r: NDArray[np.float64], s: int, e: int) -> tuple[float, float, float] | None:
        """Kasa circle fit of the hits ``s..e`` (inclusive): the centre (x, y) and radius in
        the robot frame, or None if the cluster is not an acceptable circle."""
        p = self.params
        n = float(e - s + 1)
        xy = self._cos_sin[:, s : e + 1] * r[s : e + 1]  # (2, n): x, y of each hit
        mean = np.add.reduceat(xy, _WHOLE, axis=1)  # (2, 1)
        mean /= n
        uv = xy - mean  # centred coordinates keep the fit well conditioned
        (mx,), (my,) = mean.tolist()
        # rows: uu, uv, vu, vv, z, uz, vz  (z = u^2 + v^2), summed in one call
        prod = np.empty((7, xy.shape[1]))
        np.multiply(uv[:, None], uv[None, :], out=prod[0:4].reshape(2, 2, -1))
        np.add(prod[0], prod[3], out=prod[4])
        np.multiply(uv, prod[4], out=prod[5:7])
        suu, suv, _, svv, sz, suz, svz = np.add.reduceat(prod, _WHOLE, axis=1).ravel().tolist()
        # Kasa fit in centred coordinates: [suu suv; suv svv] c = 0.5 [suz; svz]
        det = suu * svv - suv * suv
        if not abs(det) > 1e-18:
            return None
        cu = 0.5 * (svv * suz - suv * svz) / det
        cv = 0.5 * (suu * svz - suv * suz) / det
        rad = math.sqrt(max(cu * cu + cv * cv + sz / n, 0.0))
        lo, hi = p.radius_bounds
        if not (lo <= rad <= hi):
            return None
        cx, cy = mx + cu, my + cv
        # a convex post: its centre lies beyond the hits (a concave fit is a corner or wall)
        if math.hypot(cx, cy) <= float(r[s : e + 1].min()):
            return None
        if p.radius is None:
            fit_r = rad
        else:
            if not (0.5 * p.radius <= rad <= 2.0 * p.radius):
                return None
            cx, cy = self._known_radius_centre(xy, cx, cy, n)
            fit_r = float(p.radius)
        dev = xy - np.array([[cx], [cy]])
        resid = np.hypot(dev[0], dev[1])
        resid -= fit_r
        resid *= resid
        rms = math.sqrt(float(np.add.reduceat(resid, _WHOLE)[0]) / n)
        if not rms <= p.max_residual:
            return None
        return cx, cy, fit_r

    def _known_radius_centre(
        self, xy: NDArray[np.float64], cx: float, cy: float, n: float
    ) -> tuple[float, float]:
        """Keep the fitted bearing, solve the range for the known radius from every hit."""
        radius = float(self.params.radius)
        x, y = xy
        rng_c = float(np.hypot(cx, cy))  # numpy's hypot: math.hypot rounds differently
        ux, uy = cx / max(rng_c, 1e-12), cy / max(rng_c, 1e-12)
        proj = x * ux + y * uy
        perp2 = x * x + y * y - proj * proj
        rho = proj + np.sqrt(np.maximum(radius**2 - perp2, 0.0))
        rng_c = float(np.add.reduceat(rho, _WHOLE)[0]) / n
        return rng_c * ux, rng_c * uy


def extract_landmarks(
    ranges: NDArray[np.float64],
    angles: NDArray[np.float64],
    max_range: float,
    params: ExtractorParams | None = None,
) -> LandmarkObservations:
    """Find circular landmarks in a scan (ranges (B,), beam angles (B,) in the robot frame).

    A one-off :meth:`LandmarkExtractor.extract`; build a :class:`LandmarkExtractor` once to
    extract from many scans of the same scanner.
    """
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    if r.ndim != 1 or a.shape != r.shape:
        raise ValueError(
            f"ranges and angles must be 1-D arrays of the same length, got {r.shape} and {a.shape}"
        )
    return LandmarkExtractor(a, max_range, params).extract(r)
