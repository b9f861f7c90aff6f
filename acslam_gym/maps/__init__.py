"""Maps: the paper presets, a procedural generator and loaders for PNG / ROS map files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import presets
from .buildings import FAMILIES, add_landmark_posts, building_map
from .loaders import load_png, load_ros_map, occupancy_to_map, ros_occupancy, save_ros_map
from .procedural import ProceduralParams, generate
from .spec import MapError, MapSpec, box_walls

PRESETS: dict[str, Callable[[], MapSpec]] = {
    "case1": presets.case1,
    "sparse": presets.sparse,
    "compressed": presets.compressed,
    "small_room": presets.small_room,
    "empty_room": presets.empty_room,
}

#: The map the main job and ``ACSLAMExplore-v0`` use unless told otherwise.
DEFAULT_MAP = "case1"


def map_names() -> list[str]:
    """Names accepted by :func:`get_map` besides file paths (a building family ``F`` also
    as ``"F:SEED"``, e.g. ``"office:3"``; the bare name is seed 0)."""
    return [*PRESETS, "procedural", *FAMILIES]


def get_map(name: str | Path | MapSpec, seed: int | np.random.Generator | None = None) -> MapSpec:
    """Resolve a map: a preset name, ``"procedural"`` (needs ``seed``), a ``.png`` or a ROS
    ``.yaml`` path, or a :class:`MapSpec` (returned as is)."""
    if isinstance(name, MapSpec):
        return name
    key = str(name)
    if key in PRESETS:
        return PRESETS[key]()
    if key == "procedural":
        if seed is None:
            raise MapError("map 'procedural' needs a seed (an int or a numpy Generator)")
        return generate(seed)
    family, sep, family_seed = key.partition(":")
    if family in FAMILIES:
        if not sep:
            return building_map(family, 0 if seed is None else seed)
        try:
            return building_map(family, int(family_seed))
        except ValueError:
            if not family_seed.isdigit():
                raise MapError(
                    f"map {key!r}: the seed after ':' must be an integer >= 0"
                ) from None
            raise
    path = Path(key)
    if path.suffix.lower() == ".png":
        return load_png(path)
    if path.suffix.lower() in (".yaml", ".yml"):
        return load_ros_map(path)
    raise MapError(
        f"unknown map {key!r}: expected one of {map_names()} or a path to a .png or ROS .yaml file"
    )


__all__ = [
    "DEFAULT_MAP",
    "FAMILIES",
    "add_landmark_posts",
    "building_map",
    "MapError",
    "MapSpec",
    "PRESETS",
    "ProceduralParams",
    "box_walls",
    "generate",
    "get_map",
    "load_png",
    "load_ros_map",
    "ros_occupancy",
    "save_ros_map",
    "map_names",
    "occupancy_to_map",
]
