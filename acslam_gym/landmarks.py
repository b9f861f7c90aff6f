"""Landmark extraction from a laser scan, as a real robot would do it.

The scan is split into clusters of consecutive hits, each cluster gets an algebraic (Kasa)
circle fit, and the circular ones become (range, bearing) observations of the landmark's
centre. Only a range array and its beam angles are read, so the same code runs on a real
LMS100 scan (NaN ranges are invalid readings) and on the simulator's.

:func:`find_landmarks` is the compiled kernel: one pass over the beams for the clusters, then
per cluster the rejection tests and the fit, each a small function over the cluster's hits.
:class:`LandmarkExtractor` holds one scanner's beam trigonometry and work buffers;
:func:`extract_landmarks` is the same computation for a one-off scan.
:mod:`acslam_gym.sensor_reference` holds the same extraction in plain numpy (the tests'
oracle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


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

#: Slack (m) on the chord bound that lets a cluster skip the circle fit.
_CHORD_SLACK = 1e-6


@njit(cache=True)
def _breaks(r: FloatArray, valid: NDArray[np.bool_], jump: float, jump_rel: float,
            brk: NDArray[np.bool_]) -> None:
    """``brk[i]``: beams ``i - 1`` and ``i`` belong to different clusters (either is invalid,
    or the range jumps by more than ``jump + jump_rel * min(r[i - 1], r[i])``); ``brk[0]``
    and ``brk[B]`` are True."""
    b = r.shape[0]
    brk[0] = True
    brk[b] = True
    for i in range(1, b):
        brk[i] = not (valid[i - 1] and valid[i]
                      and abs(r[i] - r[i - 1]) <= min(r[i], r[i - 1]) * jump_rel + jump)


@njit(cache=True)
def _could_be_circle(r: FloatArray, cos_b: FloatArray, sin_b: FloatArray, s: int, e: int,
                     max_fit_radius: float, max_residual: float) -> bool:
    """False if beams ``s..e`` cannot pass the radius and residual tests: every hit of an
    accepted cluster lies within ``fit radius + sqrt(n) max_residual`` of the fitted centre,
    so its end points are at most twice that apart (the chord bound)."""
    dx = r[s] * cos_b[s] - r[e] * cos_b[e]
    dy = r[s] * sin_b[s] - r[e] * sin_b[e]
    reach = max_fit_radius + math.sqrt(e - s + 1) * max_residual
    return math.hypot(dx, dy) <= 2.0 * reach + _CHORD_SLACK


#: Kasa's fit is refused when the scatter matrix of the points is this close to singular
#: relative to its diagonal (1 - rho^2 of the points' x-y correlation): an exact line. A
#: post's arc is far from it; a near line that passes fits a radius far above any bound.
DEGENERATE = 1e-9


@njit(cache=True)
def _kasa_fit(x: FloatArray, y: FloatArray) -> tuple[bool, float, float, float]:
    """Kasa's algebraic circle fit of the points (x, y): (ok, centre x, centre y, radius).

    In coordinates centred on the points' mean, ``u = x - mean x``, ``v = y - mean y``,
    ``z = u^2 + v^2``, the centre ``c`` solves ``[suu suv; suv svv] c = 0.5 [suz; svz]`` and
    ``R^2 = |c|^2 + sz / n`` (``s..`` the sums over the points). ``ok`` is False for a
    degenerate (collinear) set: ``det <= DEGENERATE suu svv``, a test that does not depend
    on the points' scale (an absolute threshold on ``det`` let the rounding of an exactly
    straight wall piece through as a circle).
    """
    n = x.shape[0]
    mx = 0.0
    my = 0.0
    for i in range(n):
        mx += x[i]
        my += y[i]
    mx /= n
    my /= n
    suu = suv = svv = sz = suz = svz = 0.0
    for i in range(n):
        u = x[i] - mx
        v = y[i] - my
        uu = u * u
        vv = v * v
        z = uu + vv
        suu += uu
        suv += u * v
        svv += vv
        sz += z
        suz += u * z
        svz += v * z
    det = suu * svv - suv * suv
    if not det > DEGENERATE * suu * svv:  # 1 - (correlation of u and v)^2: collinear points
        return False, 0.0, 0.0, 0.0
    cu = 0.5 * (svv * suz - suv * svz) / det
    cv = 0.5 * (suu * svz - suv * suz) / det
    return True, mx + cu, my + cv, math.sqrt(max(cu * cu + cv * cv + sz / n, 0.0))


@njit(cache=True)
def _known_radius_centre(x: FloatArray, y: FloatArray, cx: float, cy: float,
                         radius: float) -> tuple[float, float]:
    """Keep the fitted bearing ``(ux, uy)``, solve the range for the known radius from every
    hit (``rho = p + sqrt(R^2 - q^2)``, ``p`` the hit's projection on the bearing, ``q`` its
    distance from it) and average."""
    rng_c = math.hypot(cx, cy)
    ux, uy = cx / max(rng_c, 1e-12), cy / max(rng_c, 1e-12)
    total = 0.0
    for i in range(x.shape[0]):
        proj = x[i] * ux + y[i] * uy
        perp2 = x[i] * x[i] + y[i] * y[i] - proj * proj
        total += proj + math.sqrt(max(radius**2 - perp2, 0.0))
    rng_c = total / x.shape[0]
    return rng_c * ux, rng_c * uy


@njit(cache=True)
def _rms_residual(x: FloatArray, y: FloatArray, cx: float, cy: float, radius: float) -> float:
    """RMS distance of the points from the circle (centre (cx, cy), ``radius``)."""
    total = 0.0
    for i in range(x.shape[0]):
        d = math.hypot(x[i] - cx, y[i] - cy) - radius
        total += d * d
    return math.sqrt(total / x.shape[0])


@njit(cache=True)
def find_landmarks(
    r: FloatArray,
    cos_b: FloatArray,
    sin_b: FloatArray,
    limit: float,
    jump: float,
    jump_rel: float,
    min_points: int,
    max_fit_radius: float,
    max_residual: float,
    radius_lo: float,
    radius_hi: float,
    known_radius: float,
    valid: NDArray[np.bool_],
    brk: NDArray[np.bool_],
    xs: FloatArray,
    ys: FloatArray,
    out: FloatArray,
    out_beams: IntArray,
) -> int:
    """Clusters of the scan ``r`` (beam ``i`` along ``(cos_b[i], sin_b[i])``), each fitted
    with a circle; the accepted ones go to ``out`` rows (range, bearing, radius) and
    ``out_beams`` rows (first beam, last beam, middle beam). Returns their number.

    A valid hit is ``0 < r < limit``. A cluster is rejected if a neighbour beam is valid and
    nearer than its end (it continues a nearer surface, e.g. a wall at a grazing angle),
    if it has fewer than ``min_points`` hits, fails the chord bound, the fit, the radius
    bounds, lies concave (the centre not beyond its nearest hit), or its RMS residual exceeds
    ``max_residual``. With a ``known_radius`` (> 0) the fitted radius must be within a factor
    of two of it and the centre's range is solved for it.
    ``valid``, ``brk``, ``xs`` and ``ys`` are work buffers of B, B + 1, B, B entries.
    """
    b = r.shape[0]
    for i in range(b):
        valid[i] = r[i] > 0.0 and r[i] < limit
    _breaks(r, valid, jump, jump_rel, brk)
    found = 0
    s = 0
    for e in range(b):
        if not valid[e]:
            continue
        if brk[e]:
            s = e
        if not brk[e + 1]:
            continue
        # the cluster is beams s..e
        if s > 0 and valid[s - 1] and r[s - 1] < r[s]:
            continue
        if e < b - 1 and valid[e + 1] and r[e + 1] < r[e]:
            continue
        if e - s + 1 < min_points:
            continue
        if not _could_be_circle(r, cos_b, sin_b, s, e, max_fit_radius, max_residual):
            continue
        n = e - s + 1
        x = xs[:n]
        y = ys[:n]
        nearest = math.inf
        for i in range(n):
            x[i] = cos_b[s + i] * r[s + i]
            y[i] = sin_b[s + i] * r[s + i]
            nearest = min(nearest, r[s + i])
        ok, cx, cy, rad = _kasa_fit(x, y)
        if not ok or not (radius_lo <= rad <= radius_hi):
            continue
        if math.hypot(cx, cy) <= nearest:  # a concave fit: a corner or a wall, not a post
            continue
        fit_r = rad
        if known_radius > 0.0:
            if not (0.5 * known_radius <= rad <= 2.0 * known_radius):
                continue
            cx, cy = _known_radius_centre(x, y, cx, cy, known_radius)
            fit_r = known_radius
        if not _rms_residual(x, y, cx, cy, fit_r) <= max_residual:
            continue
        out[found, 0] = math.hypot(cx, cy)
        out[found, 1] = math.atan2(cy, cx)
        out[found, 2] = fit_r
        out_beams[found, 0] = s
        out_beams[found, 1] = e
        out_beams[found, 2] = (s + e) // 2
        found += 1
    return found


class LandmarkExtractor:
    """Landmark extraction for one scanner (fixed beam angles and max range): the compiled
    :func:`find_landmarks` with this scanner's trigonometry and work buffers.

    :meth:`extract` returns fresh arrays; :meth:`extract_into` leaves the result in
    :attr:`found` and :attr:`found_beams` (rows 0..n-1, overwritten by the next call).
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
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)
        # valid hit: 0 < r < max_range - margin (NaN and +-inf compare False)
        self._limit = self.max_range - p.max_range_margin
        self._max_fit_radius = p.radius_bounds[1] if p.radius is None else float(p.radius)
        self._known_radius = -1.0 if p.radius is None else float(p.radius)
        b = self.angles.shape[0]
        self._valid = np.empty(b, dtype=np.bool_)
        self._brk = np.empty(b + 1, dtype=np.bool_)
        self._xs = np.empty(b)
        self._ys = np.empty(b)
        #: (B, 3) rows (range m, bearing rad, radius m) of the last :meth:`extract_into`.
        self.found = np.zeros((b, 3))
        #: (B, 3) rows (first beam, last beam, middle beam) of the last :meth:`extract_into`.
        self.found_beams = np.zeros((b, 3), dtype=np.int64)
        lo, hi = p.radius_bounds
        self._settings = (self._limit, float(p.jump), float(p.jump_rel), int(p.min_points),
                          float(self._max_fit_radius), float(p.max_residual), float(lo),
                          float(hi), self._known_radius)

    def extract_into(self, ranges: NDArray[np.float64]) -> int:
        """Extract from ``ranges`` (B,) into :attr:`found` / :attr:`found_beams`; returns the
        number of landmarks found."""
        r = np.asarray(ranges, dtype=np.float64)
        if r.shape != self.angles.shape:
            raise ValueError(
                "ranges and angles must be 1-D arrays of the same length, got "
                f"{r.shape} and {self.angles.shape}"
            )
        return find_landmarks(r, self._cos, self._sin, *self._settings, self._valid, self._brk,
                              self._xs, self._ys, self.found, self.found_beams)

    def extract(self, ranges: NDArray[np.float64]) -> LandmarkObservations:
        """Find the circular landmarks in one scan of ``ranges`` (B,)."""
        n = self.extract_into(ranges)
        if n == 0:
            return EMPTY
        found, beams = self.found[:n], self.found_beams[:n]
        return LandmarkObservations(
            ranges=found[:, 0].copy(),
            bearings=found[:, 1].copy(),
            radii=found[:, 2].copy(),
            first_beam=beams[:, 0].copy(),
            last_beam=beams[:, 1].copy(),
        )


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
