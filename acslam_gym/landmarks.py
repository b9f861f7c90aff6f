"""Landmark extraction from a laser scan, as a real robot would do it.

The scan is split into clusters of consecutive hits, each cluster gets an algebraic (Kasa)
circle fit, and the circular ones become (range, bearing) observations of the landmark's
centre. Only a range array and its beam angles are read, so the same code runs on a real
LMS100 scan (NaN ranges are invalid readings) and on the simulator's.
"""

from __future__ import annotations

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


def extract_landmarks(
    ranges: NDArray[np.float64],
    angles: NDArray[np.float64],
    max_range: float,
    params: ExtractorParams | None = None,
) -> LandmarkObservations:
    """Find circular landmarks in a scan (ranges (B,), beam angles (B,) in the robot frame)."""
    p = params or ExtractorParams()
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    if r.ndim != 1 or a.shape != r.shape:
        raise ValueError(
            f"ranges and angles must be 1-D arrays of the same length, got {r.shape} and {a.shape}"
        )
    valid = np.isfinite(r) & (r > 0) & (r < max_range - p.max_range_margin)
    if valid.sum() < p.min_points:
        return EMPTY
    # a cluster breaks where validity ends or the range jumps
    dr = np.abs(np.diff(r))
    cont = valid[1:] & valid[:-1] & (dr <= p.jump + p.jump_rel * np.minimum(r[1:], r[:-1]))
    starts = np.flatnonzero(valid & np.concatenate([[True], ~cont]))
    ends = np.flatnonzero(valid & np.concatenate([~cont, [True]]))
    count = ends - starts + 1
    keep = count >= p.min_points
    if not np.any(keep):
        return EMPTY
    starts, ends, count = starts[keep], ends[keep], count[keep]

    # gather the hits of the kept clusters into one flat array, contiguous per cluster
    offs = np.concatenate([[0], np.cumsum(count)[:-1]])
    idx = np.arange(int(count.sum())) + np.repeat(starts - offs, count)
    x = r[idx] * np.cos(a[idx])
    y = r[idx] * np.sin(a[idx])
    n = count.astype(np.float64)
    mx = np.add.reduceat(x, offs) / n
    my = np.add.reduceat(y, offs) / n
    cid = np.repeat(np.arange(len(starts)), count)
    u = x - mx[cid]  # centred coordinates keep the Kasa fit well conditioned
    v = y - my[cid]
    z = u * u + v * v
    suu = np.add.reduceat(u * u, offs)
    svv = np.add.reduceat(v * v, offs)
    suv = np.add.reduceat(u * v, offs)
    suz = np.add.reduceat(u * z, offs)
    svz = np.add.reduceat(v * z, offs)
    sz = np.add.reduceat(z, offs)
    # Kasa fit in centred coordinates: [suu suv; suv svv] c = 0.5 [suz; svz]
    det = suu * svv - suv * suv
    ok = np.abs(det) > 1e-18
    det = np.where(ok, det, 1.0)
    cu = 0.5 * (svv * suz - suv * svz) / det
    cv = 0.5 * (suu * svz - suv * suz) / det
    rad = np.sqrt(np.maximum(cu * cu + cv * cv + sz / n, 0.0))
    cx = mx + cu
    cy = my + cv
    if p.radius is not None:
        # keep the fitted bearing, solve the range for the known radius from every hit
        rng_c = np.hypot(cx, cy)
        ux, uy = cx / np.maximum(rng_c, 1e-12), cy / np.maximum(rng_c, 1e-12)
        proj = x * ux[cid] + y * uy[cid]
        perp2 = x * x + y * y - proj * proj
        rho = proj + np.sqrt(np.maximum(p.radius**2 - perp2, 0.0))
        rng_c = np.add.reduceat(rho, offs) / n
        cx, cy = rng_c * ux, rng_c * uy
        fit_r = np.full_like(rad, p.radius)
    else:
        fit_r = rad
    resid = np.hypot(x - cx[cid], y - cy[cid]) - fit_r[cid]
    rms = np.sqrt(np.add.reduceat(resid * resid, offs) / n)
    lo, hi = p.radius_bounds
    circular = ok & (rms <= p.max_residual) & (rad >= lo) & (rad <= hi)
    if p.radius is not None:
        circular &= (rad >= 0.5 * p.radius) & (rad <= 2.0 * p.radius)
    if not np.any(circular):
        return EMPTY
    cx, cy = cx[circular], cy[circular]
    return LandmarkObservations(
        ranges=np.hypot(cx, cy),
        bearings=np.arctan2(cy, cx),
        radii=fit_r[circular],
        first_beam=starts[circular].astype(np.int64),
        last_beam=ends[circular].astype(np.int64),
    )
