"""A seeded procedural generator of rooms, walls and landmarks (training diversity)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .presets import PRESET_LANDMARK_RADIUS
from .spec import MapSpec, box_walls


@dataclass(frozen=True)
class ProceduralParams:
    """Ranges the generator draws from. Defaults give 5-7 m worlds of 1-4 rooms.

    Attributes:
        size_range: world side lengths in metres, drawn uniformly per axis.
        max_partitions: interior walls (each with one door) drawn from 0..max_partitions.
        door_width: width of the gap in each interior wall (> robot diameter).
        landmark_range: number of landmarks, drawn uniformly (inclusive).
        landmark_radius: radius of every landmark.
        wall_clearance: minimum distance from a landmark centre to any wall.
        landmark_spacing: minimum distance between landmark centres.
        start_clearance: minimum distance from the start to walls and landmarks.
    """

    size_range: tuple[float, float] = (5.0, 7.0)
    max_partitions: int = 2
    door_width: float = 1.0
    landmark_range: tuple[int, int] = (6, 16)
    landmark_radius: float = PRESET_LANDMARK_RADIUS
    wall_clearance: float = 0.45
    landmark_spacing: float = 0.8
    start_clearance: float = 0.55


def _point_segment_distance(p: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distance from points (P, 2) to segments (N, 4): (P, N)."""
    a = seg[None, :, 0:2]
    b = seg[None, :, 2:4]
    ab = b - a
    ap = p[:, None, :] - a
    denom = np.maximum(np.sum(ab * ab, axis=-1), 1e-12)
    t = np.clip(np.sum(ap * ab, axis=-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p[:, None, :] - closest, axis=-1)


def _partition_walls(
    rng: np.random.Generator, w: float, h: float, n: int, door: float
) -> list[np.ndarray]:
    walls: list[np.ndarray] = []
    used_x: list[float] = []
    used_y: list[float] = []
    for _ in range(n):
        vertical = bool(rng.integers(2))
        length = h if vertical else w
        span = w if vertical else h
        pos = float(rng.uniform(0.35 * span, 0.65 * span))
        used = used_x if vertical else used_y
        if any(abs(pos - u) < 1.5 for u in used):
            continue
        used.append(pos)
        d0 = float(rng.uniform(0.6, length - 0.6 - door))
        pieces = [(0.0, d0), (d0 + door, length)]
        for s0, s1 in pieces:
            if s1 - s0 < 1e-6:
                continue
            if vertical:
                walls.append(np.array([pos, s0, pos, s1]))
            else:
                walls.append(np.array([s0, pos, s1, pos]))
    return walls


def generate(seed: int | np.random.Generator, params: ProceduralParams | None = None) -> MapSpec:
    """Generate a world from a seed (an int or a Generator): same seed, same map."""
    p = params or ProceduralParams()
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    w = float(round(rng.uniform(*p.size_range), 2))
    h = float(round(rng.uniform(*p.size_range), 2))
    walls = [box_walls(0.0, 0.0, w, h)]
    inner = _partition_walls(rng, w, h, int(rng.integers(0, p.max_partitions + 1)), p.door_width)
    if inner:
        walls.append(np.vstack(inner))
    wall_arr = np.vstack(walls)

    n_target = int(rng.integers(p.landmark_range[0], p.landmark_range[1] + 1))
    candidates = rng.uniform([0.0, 0.0], [w, h], size=(40 * n_target + 40, 2))
    ok = _point_segment_distance(candidates, wall_arr).min(axis=1) >= p.wall_clearance
    landmarks: list[np.ndarray] = []
    for c in candidates[ok]:
        if len(landmarks) >= n_target:
            break
        if (
            landmarks
            and np.min(np.linalg.norm(np.asarray(landmarks) - c, axis=1)) < p.landmark_spacing
        ):
            continue
        landmarks.append(c)
    lm = np.asarray(landmarks, dtype=np.float64).reshape(-1, 2)

    starts = rng.uniform([0.0, 0.0], [w, h], size=(400, 2))
    clear = _point_segment_distance(starts, wall_arr).min(axis=1) >= p.start_clearance
    if len(lm):
        clear &= np.min(np.linalg.norm(starts[:, None] - lm[None], axis=-1), axis=1) >= (
            p.start_clearance + p.landmark_radius
        )
    if not np.any(clear):  # pragma: no cover - the defaults always leave room
        raise RuntimeError("procedural generator found no free start pose")
    sx, sy = starts[np.argmax(clear)]
    theta = float(rng.uniform(-np.pi, np.pi))
    return MapSpec(
        name="procedural",
        size=(w, h),
        walls=wall_arr,
        landmarks=np.column_stack([lm, np.full(len(lm), p.landmark_radius)]),
        start_pose=(float(sx), float(sy), theta),
        meta={"generator": "procedural", "params": p},
    )
