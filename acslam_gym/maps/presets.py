"""The paper's maps (1 px = 1 cm, docs/paper-reading.md#units-and-scale): Case I and Case II.

The paper's bitmaps are lost with its figures; these presets rebuild them from the text:
a 5 m x 5 m room (the 500 x 500 px bitmap), circular landmarks, and, for Case II, a
"sparse" and a "compressed" (dense) landmark layout. Walls are only the room's outline.
"""

from __future__ import annotations

import numpy as np

from .spec import MapSpec, box_walls

#: Landmark radius used by the presets (a 12 cm diameter post).
PRESET_LANDMARK_RADIUS = 0.06
ROOM = 5.0


def _with_radius(xy: list[tuple[float, float]], r: float = PRESET_LANDMARK_RADIUS) -> np.ndarray:
    a = np.asarray(xy, dtype=np.float64)
    return np.column_stack([a, np.full(len(a), r)])


def case1() -> MapSpec:
    """Case I (Table 1, Figs. 10-14): a 5 m room with landmarks inside and outside a tour.

    ``meta["tour"]`` holds the waypoints of the closed loop that the Table 1 runs drive
    (the same trajectory for every filter).
    """
    inner = [
        (1.7, 1.7),
        (2.5, 1.55),
        (3.3, 1.7),
        (3.45, 2.5),
        (3.3, 3.3),
        (2.5, 3.45),
        (1.7, 3.3),
        (1.55, 2.5),
    ]
    outer = [
        (0.35, 1.6),
        (0.35, 3.4),
        (1.6, 4.65),
        (3.4, 4.65),
        (4.65, 3.4),
        (4.65, 1.6),
        (3.4, 0.35),
        (1.6, 0.35),
    ]
    tour = [(0.9, 0.9), (4.1, 0.9), (4.1, 4.1), (0.9, 4.1)]
    return MapSpec(
        name="case1",
        size=(ROOM, ROOM),
        walls=box_walls(0.0, 0.0, ROOM, ROOM),
        landmarks=_with_radius(inner + outer),
        start_pose=(0.9, 0.9, 0.0),
        meta={"tour": tour, "source": "paper Case I (Sec. 6.2.1), rebuilt"},
    )


def sparse() -> MapSpec:
    """Case II (a), Fig. 15(a): sparse landmarks in the 5 m room (Table 2)."""
    xy = [
        (1.25, 1.25),
        (3.75, 1.25),
        (2.5, 2.5),
        (1.25, 3.75),
        (3.75, 3.75),
        (2.5, 0.55),
        (0.55, 2.5),
        (4.45, 2.5),
        (2.5, 4.45),
    ]
    return MapSpec(
        name="sparse",
        size=(ROOM, ROOM),
        walls=box_walls(0.0, 0.0, ROOM, ROOM),
        landmarks=_with_radius(xy),
        start_pose=(0.6, 0.6, 0.0),
        meta={"source": "paper Case II sparse (Fig. 15a), rebuilt"},
    )


def compressed() -> MapSpec:
    """Case II (b), Fig. 15(b): many, closely spaced ("compressed") landmarks (Table 2).

    A 5 x 5 lattice at 0.85 m pitch with a staggered offset, leaving gaps of at least
    0.7 m between posts so that the 0.5 m wide robot can pass everywhere.
    """
    xy = []
    for i, y in enumerate(np.arange(0.65, 4.5, 0.9)):
        offset = 0.0 if i % 2 == 0 else 0.45
        for x in np.arange(0.85 + offset, 4.6, 0.9):
            xy.append((float(x), float(y)))
    # keep the start cell free
    xy = [p for p in xy if np.hypot(p[0] - 0.45, p[1] - 0.45) > 0.6]
    return MapSpec(
        name="compressed",
        size=(ROOM, ROOM),
        walls=box_walls(0.0, 0.0, ROOM, ROOM),
        landmarks=_with_radius(xy),
        start_pose=(0.45, 0.45, 0.0),
        meta={"source": "paper Case II compressed (Fig. 15b), rebuilt"},
    )


def empty_room(size: float = 3.0) -> MapSpec:
    """A small empty square room, for tests and tutorials."""
    return MapSpec(
        name="empty_room",
        size=(size, size),
        walls=box_walls(0.0, 0.0, size, size),
        landmarks=np.zeros((0, 3)),
        start_pose=(size / 2, size / 2, 0.0),
    )


def small_room() -> MapSpec:
    """A 3 m room with four landmarks: a quick map for tests and teaching."""
    return MapSpec(
        name="small_room",
        size=(3.0, 3.0),
        walls=box_walls(0.0, 0.0, 3.0, 3.0),
        landmarks=_with_radius([(1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0)]),
        start_pose=(0.5, 0.5, 0.0),
    )
