"""Map files: a PNG bitmap (paper style, dark pixels are obstacles) and ROS map_server YAML.

Both become a :class:`MapSpec`. Small, roughly circular dark blobs become landmarks (the
paper's bitmaps draw landmarks as filled circles); every other obstacle becomes the wall
segments of its outline. The image border always counts as a wall.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from .spec import MapError, MapSpec

#: Blobs up to this radius (m) that fill their bounding circle well are read as landmarks.
MAX_LANDMARK_RADIUS = 0.2


def _read_image(path: Path) -> NDArray[np.uint8]:
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError as exc:  # pragma: no cover - pillow is a dependency
        raise MapError("reading map images needs pillow") from exc
    if not path.is_file():
        raise MapError(f"{path}: map image not found")
    try:
        with Image.open(path) as img:
            return np.asarray(img.convert("L"), dtype=np.uint8)
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise MapError(f"{path}: not a readable image ({exc})") from exc


def _outline_segments(occ: NDArray[np.bool_], res: float) -> NDArray[np.float64]:
    """Wall segments along the edges between occupied and free cells, merged into runs.

    ``occ[row, col]`` with row 0 at the top of the image (the world's y = height).
    """
    h, w = occ.shape
    padded = np.pad(occ, 1, constant_values=True)
    segs: list[tuple[float, float, float, float]] = []
    # horizontal edges: between row r-1 and r (in padded coordinates)
    diff_h = padded[1:, 1:-1] != padded[:-1, 1:-1]  # (h+1, w)
    for r in range(h + 1):
        cols = np.flatnonzero(diff_h[r])
        if cols.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(cols) > 1)
        starts = np.concatenate([[cols[0]], cols[breaks + 1]])
        ends = np.concatenate([cols[breaks], [cols[-1]]]) + 1
        y = (h - r) * res
        segs.extend((s * res, y, e * res, y) for s, e in zip(starts, ends, strict=True))
    diff_v = padded[1:-1, 1:] != padded[1:-1, :-1]  # (h, w+1)
    for c in range(w + 1):
        rows = np.flatnonzero(diff_v[:, c])
        if rows.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(rows) > 1)
        starts = np.concatenate([[rows[0]], rows[breaks + 1]])
        ends = np.concatenate([rows[breaks], [rows[-1]]]) + 1
        x = c * res
        segs.extend((x, (h - s) * res, x, (h - e) * res) for s, e in zip(starts, ends, strict=True))
    return np.asarray(segs, dtype=np.float64).reshape(-1, 4)


def occupancy_to_map(
    occ: NDArray[np.bool_],
    resolution: float,
    name: str,
    start_pose: tuple[float, float, float] | None = None,
    detect_landmarks: bool = True,
) -> MapSpec:
    """Turn an occupancy bitmap (True = obstacle, row 0 at the top) into a :class:`MapSpec`."""
    if occ.ndim != 2 or occ.size == 0:
        raise MapError(f"{name}: occupancy must be a non-empty 2-D array, got shape {occ.shape}")
    if not (np.isfinite(resolution) and resolution > 0):
        raise MapError(f"{name}: resolution must be > 0 m/px, got {resolution}")
    occ = occ.astype(bool).copy()
    h, w = occ.shape
    landmarks: list[tuple[float, float, float]] = []
    if detect_landmarks and occ.any():
        labels, n = ndimage.label(occ)
        if n:
            idx = np.arange(1, n + 1)
            areas = ndimage.sum_labels(np.ones_like(labels), labels, idx)
            centres = np.asarray(ndimage.center_of_mass(occ, labels, idx)).reshape(-1, 2)
            slices = ndimage.find_objects(labels)
            for k, (area, (cr, cc), sl) in enumerate(zip(areas, centres, slices, strict=True)):
                rows = sl[0].stop - sl[0].start
                cols = sl[1].stop - sl[1].start
                radius_px = np.sqrt(area / np.pi)
                touches_border = (
                    sl[0].start == 0 or sl[1].start == 0 or sl[0].stop == h or (sl[1].stop == w)
                )
                round_enough = abs(rows - cols) <= max(2, 0.2 * max(rows, cols)) and area >= (
                    0.6 * np.pi * (max(rows, cols) / 2.0) ** 2
                )
                if (
                    radius_px * resolution <= MAX_LANDMARK_RADIUS
                    and round_enough
                    and not (touches_border)
                ):
                    landmarks.append(
                        (
                            (cc + 0.5) * resolution,
                            (h - cr - 0.5) * resolution,
                            radius_px * resolution,
                        )
                    )
                    occ[labels == k + 1] = False
    walls = _outline_segments(occ, resolution)
    if start_pose is None:
        free = ~np.pad(occ, 1, constant_values=True)
        dist = ndimage.distance_transform_edt(free)[1:-1, 1:-1]
        for lx, ly, lr in landmarks:
            rr, ccs = np.mgrid[0:h, 0:w]
            dist = np.minimum(
                dist,
                np.hypot(rr - (h - ly / resolution - 0.5), ccs - (lx / resolution - 0.5))
                - lr / resolution,
            )
        if dist.max() <= 0:
            raise MapError(f"{name}: the map has no free space")
        r, c = np.unravel_index(int(np.argmax(dist)), dist.shape)
        start_pose = ((c + 0.5) * resolution, (h - r - 0.5) * resolution, 0.0)
    size = (w * resolution, h * resolution)
    return MapSpec(
        name=name,
        size=size,
        walls=walls,
        landmarks=np.asarray(landmarks, dtype=np.float64).reshape(-1, 3),
        start_pose=start_pose,
        meta={"resolution": resolution},
    )


def load_png(
    path: str | Path,
    resolution: float = 0.01,
    threshold: int = 128,
    start_pose: tuple[float, float, float] | None = None,
) -> MapSpec:
    """Load a paper-style bitmap: pixels darker than ``threshold`` are obstacles.

    ``resolution`` is metres per pixel (0.01: the paper's 1 px = 1 cm, so a 500 x 500 px
    image is the 5 m x 5 m world).
    """
    p = Path(path)
    img = _read_image(p)
    if not 0 < threshold < 256:
        raise MapError(f"{p}: threshold must be in 1..255, got {threshold}")
    occ = img < threshold
    if occ.all():
        raise MapError(f"{p}: every pixel is darker than {threshold}: no free space")
    return occupancy_to_map(occ, resolution, p.stem, start_pose=start_pose)


_REQUIRED_YAML_KEYS = ("image", "resolution", "origin", "occupied_thresh", "free_thresh")


def load_ros_map(path: str | Path, start_pose: tuple[float, float, float] | None = None) -> MapSpec:
    """Load a ROS ``map_server`` map: a ``.yaml`` file naming a ``.pgm`` (or PNG) image.

    Follows map_server's "trinary" mode: occupancy p = (255 - v) / 255 (or v / 255 with
    ``negate: 1``); p > occupied_thresh is an obstacle. Unknown cells (between the two
    thresholds) are treated as obstacles so that the robot never plans into them.
    The world frame puts the image's lower-left corner at (0, 0); the ROS origin (the world
    pose of that corner) is kept in ``meta["ros_origin"]``. A non-zero origin yaw is rejected.
    """
    try:
        import yaml
    except ImportError as exc:  # pragma: no cover - pyyaml is a dependency
        raise MapError("reading ROS maps needs pyyaml") from exc
    p = Path(path)
    if not p.is_file():
        raise MapError(f"{p}: map yaml not found")
    try:
        meta = yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise MapError(f"{p}: not valid YAML ({exc})") from exc
    if not isinstance(meta, dict):
        raise MapError(f"{p}: expected a mapping with keys {_REQUIRED_YAML_KEYS}, got {meta!r}")
    missing = [k for k in _REQUIRED_YAML_KEYS if k not in meta]
    if missing:
        raise MapError(f"{p}: missing key(s) {missing}")
    try:
        res = float(meta["resolution"])
        occ_t = float(meta["occupied_thresh"])
        free_t = float(meta["free_thresh"])
        origin = [float(v) for v in meta["origin"]]
    except (TypeError, ValueError) as exc:
        raise MapError(f"{p}: resolution, thresholds and origin must be numbers ({exc})") from exc
    if not (res > 0 and np.isfinite(res)):
        raise MapError(f"{p}: resolution must be > 0, got {meta['resolution']}")
    if len(origin) != 3:
        raise MapError(f"{p}: origin must be [x, y, yaw], got {meta['origin']}")
    if abs(origin[2]) > 1e-9:
        raise MapError(f"{p}: origin yaw {origin[2]} is not supported (rotate the image instead)")
    if not (0.0 <= free_t < occ_t <= 1.0):
        raise MapError(
            f"{p}: need 0 <= free_thresh < occupied_thresh <= 1, got free_thresh={free_t}, "
            f"occupied_thresh={occ_t}"
        )
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise MapError(f"{p}: unknown mode {mode!r} (expected trinary, scale or raw)")
    image_path = (p.parent / str(meta["image"])).resolve()
    img = _read_image(image_path).astype(np.float64)
    occ_p = img / 255.0 if int(meta.get("negate", 0)) else (255.0 - img) / 255.0
    occ = occ_p > free_t  # occupied and unknown cells are obstacles
    if occ.all():
        raise MapError(f"{p}: the map has no free cell")
    spec = occupancy_to_map(occ, res, p.stem, start_pose=start_pose)
    spec.meta["ros_origin"] = tuple(origin)
    return spec
