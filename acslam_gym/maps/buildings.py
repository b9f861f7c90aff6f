"""Building-scale procedural maps (10-60 m) and seeded landmark posts for floor plans.

Families (:data:`FAMILIES`), each ``family(seed, size=None) -> MapSpec``, seeded and
deterministic:

* :func:`office`: a corridor through the building, rooms on both sides, one door per room
  (doors 0.9-1.1 m wide; the Pioneer's 0.5 m diameter fits with >= 0.2 m each side);
* :func:`pillar_hall`: an open hall with a grid of round pillars (the pillars are the
  landmarks);
* :func:`warehouse`: rows of shelves (0.8-1.2 m deep) with aisles 1.4-2.0 m wide and a
  cross aisle;
* :func:`turtlebot3_world`: a hexagonal arena with 3 x 3 pillars 1.1 m apart (centre to
  centre), like the TurtleBot3 simulation world;
* :func:`corridor`: one long corridor (1.5-2.5 m wide) with side alcoves.

Floor plans carry no round posts, and landmark SLAM needs landmarks:
:func:`add_landmark_posts` adds seeded posts (radius 0.06 m, as the paper's maps) in the
free space, keeping a clearance from walls, other posts and the start, so that doors and
corridors stay passable. The families call it with a density per square metre.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .presets import PRESET_LANDMARK_RADIUS
from .procedural import _point_segment_distance
from .spec import MapError, MapSpec, box_walls

#: Default clearance (m) of an added post from walls and other obstacles: a 0.5 m robot
#: passes between a post and a wall with 0.1 m to spare on each side.
POST_WALL_CLEARANCE = 0.75
#: Default minimum spacing (m) between added posts.
POST_SPACING = 1.5


def add_landmark_posts(
    spec: MapSpec,
    density: float = 0.05,
    seed: int | np.random.Generator = 0,
    *,
    radius: float = PRESET_LANDMARK_RADIUS,
    wall_clearance: float = POST_WALL_CLEARANCE,
    spacing: float = POST_SPACING,
    start_clearance: float = 1.0,
    max_posts: int | None = None,
) -> MapSpec:
    """A copy of ``spec`` with seeded round landmark posts added in its free space.

    Posts are drawn uniformly over the map (rejection sampling, at most ``20 x`` the
    target number of draws) and kept when they lie at least ``wall_clearance`` from every
    wall segment, ``spacing`` from every landmark (old and new) and ``start_clearance`` from
    the start. Target count: ``round(density * width * height)`` (posts per m^2 of the
    map's bounding box), capped by ``max_posts``. The same seed gives the same posts.

    Posts inside a closed obstacle (a wall outline's interior) cannot be told from free
    space by segments alone; floor plans from images mark such interiors with their
    outline, and a post there is simply never seen. Use ``meta["posts_added"]`` to see how
    many were placed.
    """
    if not (math.isfinite(density) and density >= 0):
        raise MapError(f"density must be a finite number >= 0 posts/m^2, got {density!r}")
    for name, v in (("radius", radius), ("wall_clearance", wall_clearance),
                    ("spacing", spacing), ("start_clearance", start_clearance)):
        if not (math.isfinite(v) and v >= 0) or (name == "radius" and v == 0):
            raise MapError(f"{name} must be a finite number > 0 m, got {v!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    w, h = spec.size
    target = int(round(density * w * h))
    if max_posts is not None:
        target = min(target, int(max_posts))
    lms = [tuple(r) for r in spec.landmarks.tolist()]
    added = 0
    start = np.asarray(spec.start_pose[:2])
    walls = spec.walls
    for _ in range(20 * target):
        if added >= target:
            break
        p = rng.uniform([wall_clearance, wall_clearance], [w - wall_clearance, h - wall_clearance])
        if np.hypot(*(p - start)) < start_clearance:
            continue
        if walls.shape[0] and _point_segment_distance(p[None, :], walls).min() < wall_clearance:
            continue
        if lms and np.min(np.hypot(*(np.asarray(lms)[:, :2] - p).T)) < spacing:
            continue
        lms.append((float(p[0]), float(p[1]), float(radius)))
        added += 1
    meta = dict(spec.meta)
    meta["posts_added"] = added
    return MapSpec(
        name=spec.name,
        size=spec.size,
        walls=walls,
        landmarks=np.asarray(lms, dtype=np.float64).reshape(-1, 3),
        start_pose=spec.start_pose,
        meta=meta,
    )


def _rng(seed: int | np.random.Generator) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def _wall_with_gaps(
    x0: float, y0: float, x1: float, y1: float, gaps: list[tuple[float, float]]
) -> list[tuple[float, float, float, float]]:
    """An axis-aligned wall from (x0, y0) to (x1, y1) with gaps ``(start, end)`` measured
    along it from (x0, y0)."""
    length = math.hypot(x1 - x0, y1 - y0)
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    cuts = [0.0]
    for a, b in sorted(gaps):
        cuts += [max(0.0, a), min(length, b)]
    cuts.append(length)
    segs = []
    for a, b in zip(cuts[::2], cuts[1::2], strict=True):
        if b - a > 1e-9:
            segs.append((x0 + ux * a, y0 + uy * a, x0 + ux * b, y0 + uy * b))
    return segs


def _size(rng: np.random.Generator, size: tuple[float, float] | None,
          lo: float, hi: float) -> tuple[float, float]:
    if size is not None:
        w, h = float(size[0]), float(size[1])
        if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
            raise MapError(f"size must be two positive numbers of metres, got {size!r}")
        return w, h
    return float(rng.uniform(lo, hi)), float(rng.uniform(lo * 0.7, hi * 0.8))


def office(seed: int | np.random.Generator = 0, size: tuple[float, float] | None = None,
           post_density: float = 0.04) -> MapSpec:
    """Offices: a corridor along x, rooms 3-5 m wide on both sides, one door each."""
    rng = _rng(seed)
    w, h = _size(rng, size, 14.0, 40.0)
    if w < 8 or h < 7:
        raise MapError(f"office needs at least 8 m x 7 m, got {w} x {h}")
    cw = float(rng.uniform(1.6, 2.4))
    cy0 = h / 2 - cw / 2
    cy1 = cy0 + cw
    walls: list[tuple[float, float, float, float]] = [tuple(r) for r in box_walls(0, 0, w, h)]
    for y_wall, below in ((cy0, True), (cy1, False)):
        xs = [0.0]
        while xs[-1] < w - 3.0:
            xs.append(min(w, xs[-1] + float(rng.uniform(3.0, 5.0))))
        if w - xs[-1] < 3.0:
            xs[-1] = w
        else:
            xs.append(w)
        gaps = []
        for a, b in zip(xs[:-1], xs[1:], strict=True):
            door = float(rng.uniform(0.9, 1.1))
            d0 = float(rng.uniform(a + 0.4, b - 0.4 - door))
            gaps.append((d0, d0 + door))
            if b < w:  # the partition between two rooms
                walls.append((b, 0.0, b, cy0) if below else (b, cy1, b, h))
        walls += _wall_with_gaps(0.0, y_wall, w, y_wall, gaps)
    spec = MapSpec(name="office", size=(w, h), walls=np.asarray(walls), landmarks=np.zeros((0, 3)),
                   start_pose=(1.0, h / 2, 0.0),
                   meta={"family": "office", "corridor_width": cw})
    return add_landmark_posts(spec, post_density, rng)


def pillar_hall(seed: int | np.random.Generator = 0, size: tuple[float, float] | None = None,
                post_density: float = 0.0) -> MapSpec:
    """An open hall with a grid of round pillars (radius 0.1-0.2 m, 2-4 m apart)."""
    rng = _rng(seed)
    w, h = _size(rng, size, 10.0, 30.0)
    spacing = float(rng.uniform(2.0, 4.0))
    radius = float(rng.uniform(0.1, 0.2))
    xs = np.arange(spacing, w - spacing / 2, spacing)
    ys = np.arange(spacing, h - spacing / 2, spacing)
    gx, gy = np.meshgrid(xs, ys)
    pillars = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, radius)])
    start = (spacing / 2, spacing / 2, 0.0)
    spec = MapSpec(name="pillar_hall", size=(w, h), walls=box_walls(0, 0, w, h),
                   landmarks=pillars, start_pose=start,
                   meta={"family": "pillar_hall", "pillar_spacing": spacing})
    return add_landmark_posts(spec, post_density, rng) if post_density > 0 else spec


def warehouse(seed: int | np.random.Generator = 0, size: tuple[float, float] | None = None,
              post_density: float = 0.03) -> MapSpec:
    """Rows of shelves along y with aisles 1.4-2.0 m wide and one cross aisle."""
    rng = _rng(seed)
    w, h = _size(rng, size, 12.0, 40.0)
    if w < 8 or h < 8:
        raise MapError(f"warehouse needs at least 8 m x 8 m, got {w} x {h}")
    walls: list[tuple[float, float, float, float]] = [tuple(r) for r in box_walls(0, 0, w, h)]
    depth = float(rng.uniform(0.8, 1.2))
    aisle = float(rng.uniform(1.4, 2.0))
    margin = 2.0  # free band along the walls
    cross = float(rng.uniform(0.35, 0.65)) * h
    cross_w = 2.0
    x = margin + aisle
    while x + depth < w - margin:
        for y0, y1 in ((margin, cross - cross_w / 2), (cross + cross_w / 2, h - margin)):
            if y1 - y0 > 1.0:
                walls += [tuple(r) for r in box_walls(x, y0, x + depth, y1)]
        x += depth + aisle
    spec = MapSpec(name="warehouse", size=(w, h), walls=np.asarray(walls),
                   landmarks=np.zeros((0, 3)), start_pose=(1.0, 1.0, 0.0),
                   meta={"family": "warehouse", "aisle_width": aisle})
    return add_landmark_posts(spec, post_density, rng)


def corridor(seed: int | np.random.Generator = 0, size: tuple[float, float] | None = None,
             post_density: float = 0.12) -> MapSpec:
    """One long corridor (1.5-2.5 m wide, 15-60 m long) with alcoves on one side."""
    rng = _rng(seed)
    length = float(rng.uniform(15.0, 60.0)) if size is None else float(size[0])
    width = float(rng.uniform(1.5, 2.5))
    depth = 2.0
    h = width + depth
    walls: list[tuple[float, float, float, float]] = [tuple(r) for r in box_walls(0, 0, length, h)]
    gaps = []
    x = 3.0
    while x + 2.0 < length - 1.0:
        a = float(rng.uniform(1.2, 2.0))
        gaps.append((x, x + a))
        x += a + float(rng.uniform(2.0, 5.0))
    walls += _wall_with_gaps(0.0, width, length, width, gaps)
    spec = MapSpec(name="corridor", size=(length, h), walls=np.asarray(walls),
                   landmarks=np.zeros((0, 3)), start_pose=(0.8, width / 2, 0.0),
                   meta={"family": "corridor", "corridor_width": width})
    return add_landmark_posts(spec, post_density, rng, wall_clearance=0.65)


def turtlebot3_world(seed: int | np.random.Generator = 0,
                     size: tuple[float, float] | None = None) -> MapSpec:
    """A hexagonal arena (2.3 m sides) with 3 x 3 pillars (radius 0.15 m) 1.1 m apart.

    The gap between two pillars is 0.8 m: the 0.5 m Pioneer fits with 0.15 m each side.
    ``seed`` only turns the start heading.
    """
    rng = _rng(seed)
    side = 2.3
    c = np.array([side + 0.2, side * math.sqrt(3) / 2 + 0.2])
    ang = np.arange(6) * math.pi / 3
    corners = c + side * np.column_stack([np.cos(ang), np.sin(ang)])
    walls = np.column_stack([corners, np.roll(corners, -1, axis=0)])
    g = np.array([-1.1, 0.0, 1.1])
    gx, gy = np.meshgrid(g, g)
    pillars = np.column_stack([gx.ravel() + c[0], gy.ravel() + c[1], np.full(9, 0.15)])
    w, h = 2 * side + 0.4, side * math.sqrt(3) + 0.4
    start = (float(c[0] - 1.65), float(c[1]), float(rng.uniform(-math.pi, math.pi)))
    return MapSpec(name="turtlebot3_world", size=(w, h), walls=walls, landmarks=pillars,
                   start_pose=start, meta={"family": "pillar_field"})


#: The map families of the exploration benchmark, by name.
FAMILIES: dict[str, Callable[..., MapSpec]] = {
    "office": office,
    "pillar_hall": pillar_hall,
    "warehouse": warehouse,
    "corridor": corridor,
    "turtlebot3_world": turtlebot3_world,
}


def building_map(family: str, seed: int | np.random.Generator = 0,
                 size: tuple[float, float] | None = None) -> MapSpec:
    """The map of ``family`` (:data:`FAMILIES`) for ``seed`` (and an optional size)."""
    if family not in FAMILIES:
        raise MapError(f"unknown map family {family!r}: expected one of {sorted(FAMILIES)}")
    return FAMILIES[family](seed, size)

