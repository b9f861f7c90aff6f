"""Section 4: frontier creation, deletion of covered frontiers, and goal selection.

Frontiers live in the frame of the SLAM estimate and are computed from the *estimated*
pose (the explorer works on what the robot knows: docs/paper-reading.md#frontiers).
A scan is ``ranges`` (B,) in metres (``max_range`` where a beam hits nothing) and
``angles`` (B,) in the robot frame (0 ahead, positive to the left).

Section 4.1 (Fig. 5): at the beams nearest the frontier directions (the paper: 0, 45, 90,
135, 180 degrees of the scan = -90, -45, 0, 45, 90 degrees in the robot frame) that reach
maximum range, a frontier is put at the end of the beam; these are ``Frontier curr``.
Section 4.2 (Figs. 6-7): after the robot has moved about one step length, the kept
frontiers (``Frontier temp``) that the current scan covers are deleted, and ``curr`` is
merged into ``temp``. The goal is the nearest kept frontier (Section 5).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acslam_gym.angles import wrap_angle

from .params import ExploreParams

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Distances closer than this (m) count as equal when ordering frontiers, so that the
#: five frontiers of one update (all at ``max_range``) are ordered by bearing.
DISTANCE_TIE = 1e-6
_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------- validation
def validate_pose(pose: ArrayLike) -> FloatArray:
    """Return ``pose`` as a finite (3,) float array ``(x, y, theta)`` or raise ValueError."""
    p = np.asarray(pose, dtype=np.float64)
    if p.shape != (3,):
        raise ValueError(f"pose must have shape (3,) (x, y, theta), got shape {p.shape}")
    x, y, th = p.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise ValueError(f"pose must be finite, got {p.tolist()!r}")
    return p


def wrap_scalar(a: float) -> float:
    """:func:`acslam_gym.angles.wrap_angle` of one float, bit for bit, without numpy."""
    return math.pi - (math.pi - a) % _TWO_PI


def validate_scan(
    ranges: ArrayLike, angles: ArrayLike, max_range: float
) -> tuple[FloatArray, FloatArray, float]:
    """Check a scan; return ``(ranges, angles, max_range)`` as floats.

    Ranges above ``max_range`` (including +inf, which some drivers report for "no
    return") are clipped to ``max_range``; NaN or negative ranges raise ValueError.
    """
    mr = float(max_range)
    if not (math.isfinite(mr) and mr > 0):
        raise ValueError(f"max_range must be a positive number of metres, got {max_range!r}")
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"ranges must have shape (B,) with B >= 1, got shape {r.shape}")
    if a.shape != r.shape:
        raise ValueError(
            f"angles must have the same shape as ranges {r.shape}, got shape {a.shape}"
        )
    _check_ranges(r)
    if not np.isfinite(a).all():
        raise ValueError(f"angles must be finite, got {a.tolist()!r}")
    return np.minimum(r, mr), np.asarray(wrap_angle(a), dtype=np.float64).reshape(r.shape), mr


def _check_ranges(r: FloatArray) -> None:
    if not r.min() >= 0:  # False for a NaN (min propagates it) or a negative range
        bad = r[np.isnan(r) | (r < 0)]
        raise ValueError(f"ranges must be >= 0 and not NaN, got {bad.tolist()!r}")


def validate_ranges(ranges: ArrayLike, max_range: float) -> FloatArray:
    """The ranges half of :func:`validate_scan`: checked and clipped to ``max_range``.

    For a scanner whose beam angles were validated once: :func:`validate_scan` returns the
    angles wrapped, and wrapping wrapped angles changes nothing, so they can be reused.
    ``max_range`` must already be a valid float.
    """
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 1 or r.size == 0:
        raise ValueError(f"ranges must have shape (B,) with B >= 1, got shape {r.shape}")
    _check_ranges(r)
    return np.minimum(r, max_range)


def _as_points(value: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2))
    arr = arr.reshape(-1, 2) if arr.shape == (2,) else arr
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2) or (2,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def default_scan_angles(n_beams: int, fov: float = math.pi) -> FloatArray:
    """Evenly spaced beam angles ``-fov/2 .. +fov/2`` (rad, robot frame), ends included."""
    if int(n_beams) != n_beams or n_beams < 1:
        raise ValueError(f"n_beams must be an integer >= 1, got {n_beams!r}")
    if not (math.isfinite(fov) and 0 < fov <= 2 * math.pi):
        raise ValueError(f"fov must be in (0, 2*pi] rad, got {fov!r}")
    if n_beams == 1:
        return np.zeros(1)
    return np.linspace(-fov / 2.0, fov / 2.0, int(n_beams))


# ---------------------------------------------------------------------- geometry
def beam_endpoints(pose: ArrayLike, ranges: ArrayLike, angles: ArrayLike) -> FloatArray:
    """World positions (B, 2) of the ends of the beams of a scan taken at ``pose``."""
    p = validate_pose(pose)
    return _endpoints(p, np.asarray(ranges, dtype=np.float64), np.asarray(angles, dtype=np.float64))


def _endpoints(p: FloatArray, r: FloatArray, angles: FloatArray) -> FloatArray:
    """:func:`beam_endpoints` of a validated pose (3,) and float arrays."""
    a = p[2] + angles
    out = np.empty((r.shape[0], 2))
    np.multiply(r, np.cos(a), out=out[:, 0])
    out[:, 0] += p[0]
    np.multiply(r, np.sin(a), out=out[:, 1])
    out[:, 1] += p[1]
    return out


def hit_points(
    pose: ArrayLike, ranges: ArrayLike, angles: ArrayLike, max_range: float, tol: float
) -> FloatArray:
    """World positions (H, 2) of the beams that hit something (``range < max_range - tol``)."""
    r, a, mr = validate_scan(ranges, angles, max_range)
    return hit_points_validated(validate_pose(pose), r, a, mr, tol)


def hit_points_validated(
    pose: FloatArray, ranges: FloatArray, angles: FloatArray, max_range: float, tol: float
) -> FloatArray:
    """:func:`hit_points` of a pose and a scan that were validated already
    (:func:`validate_pose`, :func:`validate_scan`), without checking them again."""
    p, r, a, mr = pose, ranges, angles, max_range
    hit = r < mr - tol
    return _endpoints(p, r[hit], a[hit])


def create_frontiers(
    pose: ArrayLike,
    ranges: ArrayLike,
    angles: ArrayLike,
    max_range: float,
    params: ExploreParams,
) -> FloatArray:
    """Section 4.1 / Fig. 5: the frontiers ``Frontier curr`` of one scan, (M, 2) world.

    For each direction of ``params.frontier_angles`` the nearest beam is taken (if it lies
    within ``frontier_angle_tol``); when it reaches maximum range (``range >= max_range -
    max_range_tol``) a frontier is put at the end of that beam, ``max_range`` from the
    estimated position along the beam's own angle. Five frontiers when nothing blocks,
    four when one of the five beams hits an obstacle. Order: as ``frontier_angles``.
    """
    p = validate_pose(pose)
    r, a, mr = validate_scan(ranges, angles, max_range)
    return _create(p, r, a, mr, params)


#: :func:`_frontier_beams` by (angles, frontier directions, tolerance).
_FRONTIER_BEAMS: dict[tuple, tuple[IntArray, NDArray[np.bool_]]] = {}


def _frontier_beams(
    angles: FloatArray, frontier_angles: tuple[float, ...], tol: float
) -> tuple[IntArray, NDArray[np.bool_]]:
    """For each frontier direction the nearest beam and whether it lies within ``tol``; a
    scanner's beams do not change, so this is remembered per angle set (read-only)."""
    key = (angles.dtype.str, angles.tobytes(), tuple(frontier_angles), tol)
    found = _FRONTIER_BEAMS.get(key)
    if found is None:
        wanted = np.asarray(frontier_angles, dtype=np.float64)
        diff = np.abs(
            np.asarray(wrap_angle(angles[None, :] - wanted[:, None])).reshape(len(wanted), -1)
        )
        idx = np.argmin(diff, axis=1)
        ok = diff[np.arange(len(wanted)), idx] <= tol + 1e-12
        idx.flags.writeable = ok.flags.writeable = False
        if len(_FRONTIER_BEAMS) >= 64:
            _FRONTIER_BEAMS.clear()
        found = _FRONTIER_BEAMS[key] = (idx, ok)
    return found


def _create(
    p: FloatArray, r: FloatArray, a: FloatArray, mr: float, params: ExploreParams
) -> FloatArray:
    """:func:`create_frontiers` of a validated pose and scan."""
    idx, ok = _frontier_beams(a, params.frontier_angles, params.frontier_angle_tol)
    ok = ok & (r[idx] >= mr - params.max_range_tol)
    idx = idx[ok]
    # two frontier directions may map onto the same beam of a coarse scan
    _, first = np.unique(idx, return_index=True)
    idx = idx[np.sort(first)]
    world = p[2] + a[idx]
    return np.column_stack([p[0] + mr * np.cos(world), p[1] + mr * np.sin(world)])


#: ``float(np.median(np.diff(angles)))`` by the bytes of ``angles`` (a scanner has one).
_SPACINGS: dict[tuple[str, bytes], float] = {}


def _median_spacing(angles: FloatArray) -> float:
    """The median beam spacing of sorted ``angles`` (B > 1,), remembered per angle set."""
    key = (angles.dtype.str, angles.tobytes())
    spacing = _SPACINGS.get(key)
    if spacing is None:
        spacing = float(np.median(np.diff(angles)))
        if len(_SPACINGS) >= 64:
            _SPACINGS.clear()
        _SPACINGS[key] = spacing
    return spacing


def _covered_core(
    pts: FloatArray,
    poses: FloatArray,
    ranges: FloatArray,
    angles: FloatArray,
    margin: float,
) -> NDArray[np.bool_]:
    """Coverage of ``pts`` (N, 2) by ``U`` scans sharing one sorted ``angles`` (B,).

    ``poses`` (U, 3), ``ranges`` (U, B) sorted like ``angles``. Returns (U, N) bool.
    """
    n = angles.size
    delta = pts[None, :, :] - poses[:, None, :2]  # (U, N, 2)
    rho = np.hypot(delta[..., 0], delta[..., 1])
    b = np.asarray(wrap_angle(np.arctan2(delta[..., 1], delta[..., 0]) - poses[:, 2:3]))
    b = b.reshape(rho.shape)
    spacing = _median_spacing(angles) if n > 1 else 0.0
    half = 0.5 * spacing
    i = np.searchsorted(angles, b)
    lo = np.clip(i - 1, 0, n - 1)
    hi = np.clip(i, 0, n - 1)
    in_fov = (b >= angles[0] - half) & (b <= angles[-1] + half)
    if n > 1 and (2 * math.pi - (angles[-1] - angles[0])) <= 1.5 * spacing:
        # full-circle scan: the gap between the last and the first beam is one spacing
        outside = (b < angles[0]) | (b > angles[-1])
        lo = np.where(outside, n - 1, lo)
        hi = np.where(outside, 0, hi)
        in_fov[:] = True
    rows = np.arange(poses.shape[0])[:, None]
    r_ref = np.minimum(ranges[rows, lo], ranges[rows, hi])
    return in_fov & (rho < r_ref - margin)


def covered_mask(
    points: ArrayLike,
    pose: ArrayLike,
    ranges: ArrayLike,
    angles: ArrayLike,
    max_range: float,
    margin: float,
) -> NDArray[np.bool_]:
    """Fig. 7: which ``points`` (N, 2) lie inside the area the scan covers.

    A point at distance ``rho`` and robot-frame bearing ``b`` is covered when ``b`` lies in
    the field of view (between the first and last beam, half a beam spacing of slack at
    each end; full-circle scans wrap around) and ``rho < r_ref - margin``, where ``r_ref``
    is the smaller range of the two beams bracketing ``b`` (conservative at the edges of
    obstacles).
    """
    pts = _as_points(points, "points")
    p = validate_pose(pose)
    r, a, _ = validate_scan(ranges, angles, max_range)
    return _covered(pts, p, r, a, margin)


def _covered(
    pts: FloatArray, p: FloatArray, r: FloatArray, a: FloatArray, margin: float
) -> NDArray[np.bool_]:
    """:func:`covered_mask` of validated points (N, 2), pose and scan."""
    if pts.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    order = np.argsort(a, kind="stable")
    return _covered_core(pts, p[None, :], r[None, order], a[order], margin)[0]


def _dedupe(points: FloatArray, dist: float) -> FloatArray:
    """Drop points within ``dist`` of an earlier point of the same array."""
    if points.shape[0] < 2 or dist <= 0:
        return points
    d = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    close_to_earlier = np.tril(d <= dist, k=-1).any(axis=1)
    return points[~close_to_earlier]


def _near(points: FloatArray, others: FloatArray, dist: float) -> NDArray[np.bool_]:
    """For each of ``points`` (N, 2): is any of ``others`` (M, 2) within ``dist``?"""
    if points.shape[0] == 0 or others.shape[0] == 0:
        return np.zeros(points.shape[0], dtype=bool)
    diff = points[:, None, :] - others[None, :, :]
    return (np.hypot(diff[..., 0], diff[..., 1]) <= dist).any(axis=1)


# ---------------------------------------------------------------------- known area
class ScanMemory:
    """The scans of past frontier updates: the area the robot has already covered.

    Extension to Section 4 (see :class:`FrontierMap`). Scans are stored in the SLAM frame
    (estimated pose at the time of the scan) and grouped by their beam angles so that the
    coverage test of :func:`covered_mask` is vectorised over all stored scans.
    """

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """Forget every scan."""
        # one group per distinct (sorted) angle array: [angles, poses, ranges, count]
        self._groups: list[list] = []
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def add(self, pose: FloatArray, ranges: FloatArray, angles: FloatArray) -> None:
        """Store one scan (already validated; ``ranges`` clipped to ``max_range``)."""
        order = np.argsort(angles, kind="stable")
        a = angles[order]
        r = ranges[order]
        for g in self._groups:
            if g[0].shape == a.shape and np.array_equal(g[0], a):
                break
        else:
            g = [a, np.zeros((4, 3)), np.zeros((4, a.size)), 0]
            self._groups.append(g)
        k = g[3]
        if k == g[1].shape[0]:  # grow by doubling: amortised O(1) per scan
            g[1] = np.vstack([g[1], np.zeros_like(g[1])])
            g[2] = np.vstack([g[2], np.zeros_like(g[2])])
        g[1][k] = pose
        g[2][k] = r
        g[3] = k + 1
        self._n += 1

    def covered(self, points: FloatArray, margin: float) -> NDArray[np.bool_]:
        """(N,) True where a point lies inside the area covered by any stored scan."""
        out = np.zeros(points.shape[0], dtype=bool)
        if points.shape[0] == 0:
            return out
        for a, poses, ranges, k in self._groups:
            if k:
                out |= _covered_core(points, poses[:k], ranges[:k], a, margin).any(axis=0)
        return out


def order_of(rel: FloatArray) -> IntArray:
    """:meth:`FrontierMap.ordered` from the frontiers' :meth:`FrontierMap.relative`."""
    if rel.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    dist_key = np.round(rel[:, 0] / DISTANCE_TIE)
    return np.lexsort((rel[:, 1], np.abs(rel[:, 1]), dist_key)).astype(np.int64)


# ---------------------------------------------------------------------- the frontier set
class FrontierMap:
    """The kept frontiers (``Frontier temp``) with their ages, and a give-up blacklist.

    Use :meth:`update` every control step with the estimated pose and the scan; it only
    acts (and returns True) at the first call, when the estimated position has moved at
    least ``step_length`` (or the heading turned more than ``update_angle``) since the last
    update, or when forced. An update:

    1. creates ``Frontier curr`` from the scan (:func:`create_frontiers`) and drops those
       within ``blacklist_radius`` of a blacklisted point, those within
       ``frontier_clearance`` of a hit point of the scan (extension: such a frontier can be
       neither covered nor reached) and (extension, below) those in the area already
       covered by an earlier update's scan;
    2. deletes the kept frontiers that the current scan covers (:func:`covered_mask`,
       Fig. 7), and ages the survivors by one update;
    3. merges ``curr`` into ``temp``: a new frontier within ``merge_distance`` of a kept one
       (or of an earlier new one) is a duplicate and dropped, the others are appended with
       age 0.

    Extension (``params.remember_scans``, default on): the scans of past updates are
    kept (:class:`ScanMemory`) and a new frontier that lies inside the area one of them
    covered (Fig. 7's test with ``coverage_margin``) is not created. The paper tests only
    the current scan, which deletes covered *kept* frontiers but recreates frontiers in
    already explored space whenever the robot comes back; in a closed room exploration
    would then never end. With the memory a frontier is always outside the known area.

    ``ages`` counts frontier updates since a frontier was created.
    """

    def __init__(self, params: ExploreParams | None = None) -> None:
        self.params = params if params is not None else ExploreParams()
        self.reset()

    # -------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget every frontier, the blacklist and the last update pose."""
        self._points: FloatArray = np.zeros((0, 2))
        self._ages: IntArray = np.zeros(0, dtype=np.int64)
        self._current: FloatArray = np.zeros((0, 2))
        self._blacklist: FloatArray = np.zeros((0, 2))
        self._last_pose: FloatArray | None = None
        self._n_updates = 0
        self._memory = ScanMemory()

    @property
    def frontiers(self) -> FloatArray:
        """(N, 2) kept frontiers (``Frontier temp``), world frame (a copy)."""
        return self._points.copy()

    @property
    def ages(self) -> IntArray:
        """(N,) number of updates each kept frontier has survived (a copy)."""
        return self._ages.copy()

    @property
    def current(self) -> FloatArray:
        """(M, 2) ``Frontier curr`` of the last update, after the blacklist (a copy)."""
        return self._current.copy()

    @property
    def blacklist(self) -> FloatArray:
        """(P, 2) given-up points (a copy)."""
        return self._blacklist.copy()

    @property
    def n_updates(self) -> int:
        """Number of frontier updates since the last :meth:`reset`."""
        return self._n_updates

    @property
    def n_remembered_scans(self) -> int:
        """Number of update scans in the known-area memory."""
        return len(self._memory)

    def is_known(self, points: ArrayLike) -> NDArray[np.bool_]:
        """(N,) whether each point lies in the area covered by a past update's scan."""
        pts = _as_points(points, "points")
        return self._memory.covered(pts, self.params.coverage_margin)

    @property
    def last_update_pose(self) -> FloatArray | None:
        """The estimated pose of the last update, or None before the first."""
        return None if self._last_pose is None else self._last_pose.copy()

    def __len__(self) -> int:
        return int(self._points.shape[0])

    # -------------------------------------------------------------- update
    def needs_update(self, pose: ArrayLike) -> bool:
        """True at the first call and after moving ``step_length`` / turning ``update_angle``."""
        return self._due(validate_pose(pose))

    def _due(self, p: FloatArray) -> bool:
        """:meth:`needs_update` of a validated pose."""
        if self._last_pose is None:
            return True
        x, y, th = p.tolist()
        lx, ly, lth = self._last_pose.tolist()
        moved = math.hypot(x - lx, y - ly)
        turned = abs(wrap_scalar(th - lth))
        return moved >= self.params.step_length or turned > self.params.update_angle

    def update(
        self,
        pose: ArrayLike,
        ranges: ArrayLike,
        angles: ArrayLike,
        max_range: float,
        *,
        force: bool = False,
    ) -> bool:
        """Run a frontier update (Section 4.1-4.2) if due; return whether it ran."""
        p = validate_pose(pose)
        r, a, mr = validate_scan(ranges, angles, max_range)
        return self.update_validated(p, r, a, mr, force=force)

    def update_validated(
        self,
        pose: FloatArray,
        ranges: FloatArray,
        angles: FloatArray,
        max_range: float,
        *,
        force: bool = False,
    ) -> bool:
        """:meth:`update` of a pose and a scan that were validated already
        (:func:`validate_pose`, :func:`validate_scan`), without checking them again."""
        p, r, a, mr = pose, ranges, angles, max_range
        if not (force or self._due(p)):
            return False
        prm = self.params
        curr = _create(p, r, a, mr, prm)
        curr = curr[~_near(curr, self._blacklist, prm.blacklist_radius)]
        if prm.frontier_clearance > 0:
            hits = _endpoints(p, r, a)[r < mr - prm.max_range_tol]
            curr = curr[~_near(curr, hits, prm.frontier_clearance)]
        if prm.remember_scans:
            curr = curr[~self._memory.covered(curr, prm.coverage_margin)]
            self._memory.add(p, r, a)
        keep = ~_covered(self._points, p, r, a, prm.coverage_margin)
        n_deleted = int(np.count_nonzero(~keep))
        self._points = self._points[keep]
        self._ages = self._ages[keep] + 1
        curr = _dedupe(curr, prm.merge_distance)
        new = curr[~_near(curr, self._points, prm.merge_distance)]
        self._points = np.vstack([self._points, new])
        self._ages = np.concatenate([self._ages, np.zeros(new.shape[0], dtype=np.int64)])
        self._current = curr
        self._last_pose = p.copy()
        self._n_updates += 1
        if logger.isEnabledFor(logging.DEBUG):
            logger.debug(
                "frontier update %d at %s: %d created, %d new, %d deleted, %d kept",
                self._n_updates,
                p.round(3).tolist(),
                curr.shape[0],
                new.shape[0],
                n_deleted,
                self._points.shape[0],
            )
        return True

    def contains(self, point: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether a kept frontier lies within ``tol`` (m) of ``point`` (2,)."""
        q = np.asarray(point, dtype=np.float64)
        if len(self) == 0:
            return False
        d = self._points - q
        return bool((np.hypot(d[:, 0], d[:, 1]) <= tol).any())

    # -------------------------------------------------------------- editing
    def add(self, points: ArrayLike) -> int:
        """Add frontiers by hand (tests, a higher-level planner); merged like ``curr``.

        Points near a blacklisted point or a kept frontier are dropped. Returns the number
        added.
        """
        pts = _dedupe(_as_points(points, "points"), self.params.merge_distance)
        pts = pts[~_near(pts, self._blacklist, self.params.blacklist_radius)]
        pts = pts[~_near(pts, self._points, self.params.merge_distance)]
        self._points = np.vstack([self._points, pts])
        self._ages = np.concatenate([self._ages, np.zeros(pts.shape[0], dtype=np.int64)])
        return int(pts.shape[0])

    def _resolve(self, index_or_point: int | ArrayLike) -> int:
        if isinstance(index_or_point, (int, np.integer)):
            i = int(index_or_point)
            if not -len(self) <= i < len(self):
                raise ValueError(f"frontier index {i} out of range for {len(self)} frontiers")
            return i % len(self)
        q = np.asarray(index_or_point, dtype=np.float64)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise ValueError(
                f"expected a frontier index or a finite (2,) point, got {index_or_point!r}"
            )
        if len(self) == 0:
            return -1
        d = np.hypot(*(self._points - q).T)
        i = int(np.argmin(d))
        return i if d[i] <= max(self.params.merge_distance, 1e-9) else -1

    def remove(self, index_or_point: int | ArrayLike) -> FloatArray | None:
        """Remove one frontier (e.g. reached) without blacklisting; return it or None.

        A point selects the nearest kept frontier within ``merge_distance`` of it.
        """
        i = self._resolve(index_or_point)
        if i < 0:
            return None
        removed = self._points[i].copy()
        self._points = np.delete(self._points, i, axis=0)
        self._ages = np.delete(self._ages, i)
        return removed

    def remove_within(self, point: ArrayLike, radius: float) -> FloatArray:
        """Remove every frontier within ``radius`` of ``point`` (reached); return them (R, 2)."""
        q = np.asarray(point, dtype=np.float64).reshape(-1)[:2]
        if q.shape != (2,) or not np.isfinite(q).all():
            raise ValueError(f"point must be a finite (2,) position, got {point!r}")
        if len(self) == 0:
            return np.zeros((0, 2))
        d = self._points - q
        hit = np.hypot(d[:, 0], d[:, 1]) <= radius
        if not hit.any():
            return np.zeros((0, 2))
        removed = self._points[hit]
        self._points = self._points[~hit]
        self._ages = self._ages[~hit]
        return removed

    def discard(self, mask: ArrayLike) -> FloatArray:
        """Remove the kept frontiers where ``mask`` (N,) is True, without blacklisting
        (e.g. frontiers found to lie on an obstacle); return them (R, 2)."""
        m = np.asarray(mask, dtype=bool).reshape(-1)
        if m.shape != (len(self),):
            raise ValueError(f"mask must have shape ({len(self)},), got shape {m.shape}")
        removed = self._points[m]
        self._points = self._points[~m]
        self._ages = self._ages[~m]
        return removed

    def give_up(self, index_or_point: int | ArrayLike) -> FloatArray:
        """Give a frontier up: blacklist its position and remove it.

        ``index_or_point`` is an index into :attr:`frontiers` or a (2,) point (the nearest
        kept frontier within ``merge_distance`` is taken; if there is none, the point itself
        is blacklisted). Every kept frontier within ``blacklist_radius`` of the blacklisted
        point is removed too, and no frontier will be created within ``blacklist_radius``
        of it until :meth:`reset`. Returns the blacklisted point (2,).
        """
        i = self._resolve(index_or_point)
        if i >= 0:
            point = self._points[i].copy()
        else:
            point = np.asarray(index_or_point, dtype=np.float64).copy()
        self._blacklist = np.vstack([self._blacklist, point[None, :]])
        if len(self):
            near = np.hypot(*(self._points - point).T) <= self.params.blacklist_radius
            if i >= 0:
                near[i] = True
            self._points = self._points[~near]
            self._ages = self._ages[~near]
        logger.debug("frontier %s given up (blacklisted)", point.round(3).tolist())
        return point

    # -------------------------------------------------------------- goal selection
    def relative(self, pose: ArrayLike) -> FloatArray:
        """(N, 2) ``(distance m, robot-frame bearing rad)`` of each kept frontier."""
        p = validate_pose(pose)
        delta = self._points - p[:2]
        dist = np.hypot(delta[:, 0], delta[:, 1])
        bearing = np.asarray(wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - p[2]))
        return np.column_stack([dist, bearing.reshape(-1)])

    def ordered(self, pose: ArrayLike) -> IntArray:
        """Indices of the kept frontiers sorted by distance, then |bearing|, then bearing.

        Distances within :data:`DISTANCE_TIE` count as equal, so the frontiers of one
        update (all at ``max_range``) come straight-ahead first. ``ordered(pose)[0]`` is
        the goal of Section 5.
        """
        return order_of(self.relative(pose))

    def nearest(self, pose: ArrayLike) -> int | None:
        """Index of the nearest kept frontier (the goal of Section 5), or None if none."""
        order = self.ordered(pose)
        return int(order[0]) if order.size else None

    def top_k(self, pose: ArrayLike, k: int) -> tuple[FloatArray, NDArray[np.bool_]]:
        """The ``k`` nearest frontiers as fixed-size features for a learned policy.

        Returns ``features`` (k, 4) with rows ``(x_r, y_r, distance, bearing)`` in the robot
        frame (x ahead, y left), in :meth:`ordered` order and zero-padded, and ``mask``
        (k,) True for real rows.
        """
        if int(k) != k or k < 0:
            raise ValueError(f"k must be an integer >= 0, got {k!r}")
        k = int(k)
        rel = self.relative(pose)
        order = self.ordered(pose)[:k]
        feats = np.zeros((k, 4))
        mask = np.zeros(k, dtype=bool)
        m = order.size
        if m:
            d = rel[order, 0]
            b = rel[order, 1]
            feats[:m] = np.column_stack([d * np.cos(b), d * np.sin(b), d, b])
            mask[:m] = True
        return feats, mask
