"""Section 5: the potential field (Eq. 17-22) and its conversion to (v, omega) commands.

All field functions are vectorised over query positions: ``pos`` may be a single (2,)
point or any (..., 2) array (for example the (n, n, 2) grid of Fig. 18), and they return
vectors of the same leading shape. Field vectors are velocities in m/s (Eq. 22 takes the
length of the summed vector as the speed).

Conventions (docs/developer/conventions.md): world frame, metres, angles wrapped to (-pi, pi].
``theta`` in Eq. 17-20 is the direction from the query position to the goal / obstacle,
so ``(cos theta, sin theta)`` points *towards* it and the repulsion carries a minus sign.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frontiers import wrap_scalar
from .params import ExploreParams

FloatArray = NDArray[np.float64]

#: Distances below this (m) count as "on top of" the obstacle: the direction is undefined
#: and the fallback direction is used instead.
_ZERO_DISTANCE = 1e-12
_DEFAULT_FALLBACK = np.array([1.0, 0.0])


# ---------------------------------------------------------------------- input checks
def _as_points(value: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2), got shape {arr.shape}")
    if arr.ndim == 1:  # one point: cheaper without numpy
        x, y = arr.tolist()
        finite = math.isfinite(x) and math.isfinite(y)
    else:
        finite = bool(np.isfinite(arr).all())
    if not finite:
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def _as_point_set(value: ArrayLike | None, name: str) -> FloatArray:
    if value is None:
        return np.zeros((0, 2))
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must have shape (K, 2), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {arr.tolist()!r}")
    return arr


def _checked_fallback(fallback: ArrayLike | None) -> FloatArray | None:
    """``fallback`` as a checked (2,) float array, None for the default (+x); it is
    normalised (:func:`_unit`) only when a term needs it."""
    if fallback is None:
        return None
    f = np.asarray(fallback, dtype=np.float64)
    if f.shape != (2,) or not np.isfinite(f).all() or not f.any():
        raise ValueError(
            f"fallback direction must be a finite non-zero (2,) vector, got {f.tolist()!r}"
        )
    return f


def _unit(f: FloatArray | None) -> FloatArray:
    return _DEFAULT_FALLBACK if f is None else f / np.hypot(f[0], f[1])


# ---------------------------------------------------------------------- Eq. 17-18
def attractive(pos: ArrayLike, goal: ArrayLike | None, params: ExploreParams) -> FloatArray:
    """Attractive (goal) vector, Eq. 17-18.

    With ``d`` the distance and ``theta`` the direction from ``pos`` to ``goal``::

        (dx_G, dy_G) = 0                                   if d <  r_G
                     = alpha (d - r_G) (cos th, sin th)    if r_G <= d <= s_G + r_G
                     = alpha s_G (cos th, sin th)          if d >  s_G + r_G

    The field is continuous in ``d``; it is 0 at ``d = 0`` (no NaN). ``goal=None`` (no
    frontier) gives the zero field.

    Args:
        pos: (2,) or (..., 2) query positions (m).
        goal: (2,) goal position (m), or None.
        params: the gains and radii.

    Returns:
        (..., 2) vectors in m/s.
    """
    p = _as_points(pos, "pos")
    if goal is None:
        return np.zeros_like(p)
    g = _as_points(goal, "goal")
    if g.shape != (2,):
        raise ValueError(f"goal must have shape (2,), got shape {g.shape}")
    delta = g - p
    d = np.hypot(delta[..., 0], delta[..., 1])
    magnitude = np.where(
        d < params.r_G,
        0.0,  # Eq. 17-18, first case
        np.where(
            d <= params.s_G + params.r_G,
            params.alpha * (d - params.r_G),  # second case
            params.alpha * params.s_G,  # third case
        ),
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(d[..., None] > _ZERO_DISTANCE, delta / d[..., None], 0.0)
    return magnitude[..., None] * unit


def attractive_along(
    pos: ArrayLike,
    waypoint: ArrayLike,
    remaining: float,
    params: ExploreParams,
    *,
    goal: ArrayLike | None = None,
) -> FloatArray:
    """Eq. 17-18 along a planned path (extension, :mod:`.planner`).

    The magnitude is that of Eq. 17-18 for a goal ``remaining`` metres away along the path
    (0 inside ``r_G``, ``alpha (d - r_G)`` on the ramp, ``alpha s_G`` beyond), the direction
    points from ``pos`` (2,) to ``waypoint`` (2,), the path's look-ahead point. When the
    waypoint is the goal and the path is straight this is :func:`attractive` exactly. If
    ``pos`` is on the waypoint, the direction to ``goal`` is used (zero without one).
    Returns (2,) in m/s.
    """
    p = _as_points(pos, "pos")
    w = _as_points(waypoint, "waypoint")
    if p.shape != (2,) or w.shape != (2,):
        raise ValueError(f"pos and waypoint must have shape (2,), got {p.shape} and {w.shape}")
    d = float(remaining)
    if not (math.isfinite(d) and d >= 0):
        raise ValueError(f"remaining must be a finite distance >= 0 m, got {remaining!r}")
    if d < params.r_G:
        magnitude = 0.0  # Eq. 17-18, first case
    elif d <= params.s_G + params.r_G:
        magnitude = params.alpha * (d - params.r_G)  # second case
    else:
        magnitude = params.alpha * params.s_G  # third case
    delta = w - p
    n = math.hypot(delta[0], delta[1])
    if n <= _ZERO_DISTANCE and goal is not None:
        delta = _as_points(goal, "goal") - p
        n = math.hypot(delta[0], delta[1])
    if n <= _ZERO_DISTANCE:
        return np.zeros(2)
    return magnitude * delta / n


# ---------------------------------------------------------------------- Eq. 19-20
def _repulsion_terms(
    pos: FloatArray,
    centres: FloatArray,
    radius: FloatArray | float,
    width: float,
    gain: float,
    cap: float,
    style: str,
    fallback: FloatArray | None,
) -> FloatArray:
    """Per-centre vectors of Eq. 19-20, shape (..., K, 2); ``radius`` is scalar or (K,).

    ``fallback`` is the checked, not yet normalised away direction at ``d = 0``
    (:func:`_checked_fallback`).
    """
    away = pos[..., None, :] - centres  # (..., K, 2): from the obstacle to the robot
    d = np.hypot(away[..., 0], away[..., 1])  # (..., K)
    on_top = d <= _ZERO_DISTANCE
    if on_top.any():
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(on_top[..., None], _unit(fallback), away / d[..., None])
    else:
        unit = away / d[..., None]
    r = np.asarray(radius, dtype=np.float64)
    inside = d < r
    ramp = (d >= r) & (d <= width + r)
    magnitude = np.where(ramp, gain * (width + r - d), 0.0)  # Eq. 19-20 second and third case
    out = magnitude[..., None] * unit
    if style == "paper":
        # Eq. 19-20 first case literally: -sign(cos th) * inf, -sign(sin th) * inf, with
        # (cos th, sin th) pointing to the obstacle, i.e. +sign of the "away" unit vector.
        capped = cap * np.sign(unit)
    else:
        capped = cap * unit  # radial: the capped magnitude along the away direction
    return np.where(inside[..., None], capped, out)


def repulsive_terms(
    pos: ArrayLike,
    obstacles: ArrayLike | None,
    params: ExploreParams,
    *,
    radii: ArrayLike | None = None,
    fallback: ArrayLike | None = None,
) -> FloatArray:
    """Per-obstacle repulsive vectors, Eq. 19-20 (typo fix:
    docs/paper-reading.md#potential-field).

    With ``d`` the distance and ``theta`` the direction from ``pos`` to obstacle ``k``::

        (dx_O, dy_O) = capped "infinite" vector            if d <  r_O
                     = -beta (s_O + r_O - d) (cos th, sin th)  if r_O <= d <= s_O + r_O
                     = 0                                   if d >  s_O + r_O

    Inside ``r_O`` the vector is ``repulsion_cap`` long and points away from the obstacle
    (``repulsion_style="radial"``), or is ``(-sign(cos th), -sign(sin th)) * repulsion_cap``
    (``"paper"``). There is a deliberate jump at ``d = r_O`` (from ``beta * s_O`` to the
    cap), as in the paper; the ramp is continuous at ``d = s_O + r_O``. At ``d = 0`` the
    direction is undefined and ``fallback`` (a (2,) vector, default +x) is used as the
    "away" direction, so the field is finite everywhere.

    Args:
        pos: (2,) or (..., 2) query positions (m).
        obstacles: (K, 2) obstacle centres (the SLAM landmarks), K may be 0.
        params: gains and radii.
        radii: optional (K,) landmark radii (m); then ``r_O[k] = radii[k] + robot_radius +
            obstacle_margin`` instead of the common ``params.r_O``.
        fallback: away direction used at ``d = 0``.

    Returns:
        (..., K, 2) vectors in m/s.
    """
    p = _as_points(pos, "pos")
    obs = _as_point_set(obstacles, "obstacles")
    if radii is None:
        r: FloatArray | float = params.r_O
    else:
        rr = np.asarray(radii, dtype=np.float64).reshape(-1)
        if rr.shape != (obs.shape[0],) or not np.isfinite(rr).all() or (rr < 0).any():
            raise ValueError(
                f"radii must be {obs.shape[0]} finite values >= 0, got {rr.tolist()!r}"
            )
        r = rr + params.robot_radius + params.obstacle_margin
    return _repulsion_terms(
        p,
        obs,
        r,
        params.s_O,
        params.beta,
        params.repulsion_cap,
        params.repulsion_style,
        _checked_fallback(fallback),
    )


def repulsive(
    pos: ArrayLike,
    obstacles: ArrayLike | None,
    params: ExploreParams,
    *,
    radii: ArrayLike | None = None,
    fallback: ArrayLike | None = None,
) -> FloatArray:
    """Summed repulsion of all obstacles, ``sum_k (dx_O^k, dy_O^k)`` of Eq. 19-22.

    See :func:`repulsive_terms` for the per-obstacle cases. Returns (..., 2) in m/s.
    """
    return repulsive_terms(pos, obstacles, params, radii=radii, fallback=fallback).sum(axis=-2)


def repulsive_points(
    pos: ArrayLike,
    hit_points: ArrayLike | None,
    params: ExploreParams,
    *,
    fallback: ArrayLike | None = None,
) -> FloatArray:
    """Extension (not in the paper): repulsion from the scan's hit points (walls).

    The paper's obstacles are only its landmarks; walls are not in the SLAM map. Each hit
    point ``i`` gets the Eq. 19-20 vector with its own radii: ``r_W = robot_radius +
    wall_margin`` (a point has no size), ring width ``s_W``, gain ``beta_W`` and cap
    ``wall_cap`` (radial). A wall returns many points, so the terms are combined by
    ``params.wall_normalisation``:

    - ``"capped"``: the sum, its magnitude capped at that of the strongest single term: a
      flat wall pushes like its nearest point, and the walls of a corridor (or two posts
      of a gap) cancel instead of pushing hard in the direction of what is left over;
    - ``"strongest"``: direction of the sum, magnitude of the strongest single term (zero if
      the terms cancel exactly); in a corridor the small remainder of two opposite walls is
      scaled up to a full push, so the robot swings from wall to wall;
    - ``"mean"``: the sum divided by the number of points within ``s_W + r_W``;
    - ``"sum"``: the plain sum (a wall seen by many beams dominates everything).

    Args:
        pos: (2,) or (..., 2) query positions (m).
        hit_points: (N, 2) world positions of the beams that hit something; N may be 0.
        params: radii, gain, cap and normalisation.
        fallback: away direction used at ``d = 0``.

    Returns:
        (..., 2) vectors in m/s.
    """
    p = _as_points(pos, "pos")
    pts = _as_point_set(hit_points, "hit_points")
    if pts.shape[0] == 0:
        return np.zeros_like(p)
    terms = _repulsion_terms(
        p,
        pts,
        params.r_W,
        params.s_W,
        params.beta_W,
        params.wall_cap,
        "radial",
        _checked_fallback(fallback),
    )
    total = terms.sum(axis=-2)
    if params.wall_normalisation == "sum":
        return total
    mags = np.hypot(terms[..., 0], terms[..., 1])  # (..., N)
    if params.wall_normalisation == "mean":
        n_active = np.count_nonzero(mags > 0.0, axis=-1)
        return total / np.maximum(n_active, 1)[..., None]
    strongest = mags.max(axis=-1)
    norm = np.hypot(total[..., 0], total[..., 1])
    capped = params.wall_normalisation == "capped"
    if total.ndim == 1:  # one query position
        if norm <= 1e-12:
            return total * 0.0
        return total * (min(1.0, strongest / norm) if capped else strongest / norm)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(norm > 1e-12, strongest / norm, 0.0)
    if capped:
        scale = np.minimum(scale, 1.0)
    return total * scale[..., None]


# ---------------------------------------------------------------------- Eq. 21-22
def total_field(
    pos: ArrayLike,
    goal: ArrayLike | None,
    obstacles: ArrayLike | None,
    params: ExploreParams,
    *,
    hit_points: ArrayLike | None = None,
    radii: ArrayLike | None = None,
    fallback: ArrayLike | None = None,
) -> FloatArray:
    """The integrated field, Eq. 21-22: attraction + sum of the repulsions.

    ``dx = dx_G + sum_k dx_O^k`` (Eq. 21), ``dy = dy_G + sum_k dy_O^k`` (Eq. 22), plus the
    hit-point term of :func:`repulsive_points` when ``params.use_scan_points`` and
    ``hit_points`` is given. Vectorised over ``pos`` (..., 2); returns (..., 2) in m/s.
    """
    field = attractive(pos, goal, params) + repulsive(
        pos, obstacles, params, radii=radii, fallback=fallback
    )
    if params.use_scan_points and hit_points is not None:
        field = field + repulsive_points(pos, hit_points, params, fallback=fallback)
    return field


def field_on_grid(
    center: ArrayLike,
    half_width: float,
    n: int,
    goal: ArrayLike | None,
    obstacles: ArrayLike | None,
    params: ExploreParams,
    *,
    hit_points: ArrayLike | None = None,
    radii: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Eq. 21-22 sampled on an ``n x n`` grid around ``center`` (the vector plot of Fig. 18).

    Args:
        center: (2,) grid centre (m), e.g. the robot position.
        half_width: the grid spans ``center +- half_width`` on both axes (m).
        n: samples per axis (>= 2).
        goal: as in :func:`total_field`.
        obstacles: as in :func:`total_field`.
        params: as in :func:`total_field`.
        hit_points: as in :func:`total_field`.
        radii: as in :func:`total_field`.

    Returns:
        ``X, Y, U, V``, each (n, n), ready for ``matplotlib.pyplot.quiver(X, Y, U, V)``.
    """
    c = _as_points(center, "center")
    if c.shape != (2,):
        raise ValueError(f"center must have shape (2,), got shape {c.shape}")
    if not (math.isfinite(half_width) and half_width > 0):
        raise ValueError(f"half_width must be a positive number of metres, got {half_width!r}")
    if int(n) != n or n < 2:
        raise ValueError(f"n must be an integer >= 2, got {n!r}")
    xs = np.linspace(c[0] - half_width, c[0] + half_width, int(n))
    ys = np.linspace(c[1] - half_width, c[1] + half_width, int(n))
    X, Y = np.meshgrid(xs, ys)
    field = total_field(
        np.stack([X, Y], axis=-1), goal, obstacles, params, hit_points=hit_points, radii=radii
    )
    return X, Y, field[..., 0], field[..., 1]


# ---------------------------------------------------------------------- Eq. 22 -> (v, omega)
def to_velocity_command(
    dx: float, dy: float, pose: ArrayLike, params: ExploreParams
) -> tuple[float, float]:
    """Turn the field vector of Eq. 21-22 into differential-drive commands ``(v, omega)``.

    Eq. 22 gives the desired speed ``s = sqrt(dx^2 + dy^2)`` and heading ``phi =
    atan2(dy, dx)``. A differential drive cannot move sideways, so with the heading error
    ``e = wrap(phi - theta)``::

        omega = clip(k_omega * e, -omega_max, omega_max)
        v     = clip(s * cos(e), 0, v_max)   if |e| < pi/2,   else 0   (turn on the spot)

    Extension ``heading_deadband``: ``omega = 0`` while ``|e| <= heading_deadband``.

    The robot never reverses. A zero field (inside the goal disc, no obstacle near) gives
    ``(0, 0)``.

    Args:
        dx: field vector x component (m/s), world frame.
        dy: field vector y component (m/s), world frame.
        pose: (3,) ``(x, y, theta)``; only ``theta`` is used.
        params: ``v_max``, ``omega_max``, ``k_omega``.

    Returns:
        ``(v, omega)`` in m/s and rad/s, both finite.
    """
    dx = float(dx)
    dy = float(dy)
    if not (math.isfinite(dx) and math.isfinite(dy)):
        raise ValueError(f"field vector must be finite, got ({dx!r}, {dy!r})")
    p = np.asarray(pose, dtype=np.float64)
    if p.shape != (3,) or not all(map(math.isfinite, p.tolist())):
        raise ValueError(f"pose must be 3 finite numbers (x, y, theta), got {p.tolist()!r}")
    speed = math.hypot(dx, dy)  # Eq. 22: v = sqrt(dx^2 + dy^2)
    if speed <= 1e-12:
        return 0.0, 0.0
    heading = math.atan2(dy, dx)  # Eq. 22: theta = atan2(dy, dx)
    err = wrap_scalar(heading - float(p[2]))
    steer = err if abs(err) > params.heading_deadband else 0.0  # extension: deadband
    omega = min(max(params.k_omega * steer, -params.omega_max), params.omega_max)
    v = speed * math.cos(err) if abs(err) < math.pi / 2.0 else 0.0
    v = min(max(v, 0.0), params.v_max)
    return float(v), float(omega)
