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
    all_obstacles = occ.copy()
    landmarks: list[tuple[float, float, float]] = []
    if detect_landmarks and occ.any():
        labels, n = ndimage.label(occ)
        if n:
            idx = np.arange(1, n + 1)
            areas = np.bincount(labels.ravel(), minlength=n + 1)[1:]
            slices = ndimage.find_objects(labels)
            posts: list[int] = []
            for k, (area, sl) in enumerate(zip(areas, slices, strict=True)):
                rows = sl[0].stop - sl[0].start
                cols = sl[1].stop - sl[1].start
                radius_px = np.sqrt(area / np.pi)
                touches_border = (
                    sl[0].start == 0 or sl[1].start == 0 or sl[0].stop == h or (sl[1].stop == w)
                )
                round_enough = abs(rows - cols) <= max(2, 0.2 * max(rows, cols)) and area >= (
                    0.6 * np.pi * (max(rows, cols) / 2.0) ** 2
                )
                if radius_px * resolution <= MAX_LANDMARK_RADIUS and round_enough and not (
                    touches_border
                ):
                    posts.append(k)
            if posts:
                ids = idx[posts]
                centres = np.asarray(ndimage.center_of_mass(occ, labels, ids)).reshape(-1, 2)
                for (cr, cc), k in zip(centres, posts, strict=True):
                    landmarks.append((
                        (cc + 0.5) * resolution,
                        (h - cr - 0.5) * resolution,
                        float(np.sqrt(areas[k] / np.pi)) * resolution,
                    ))
                is_post = np.zeros(n + 1, dtype=bool)
                is_post[ids] = True
                occ[is_post[labels]] = False
    walls = _outline_segments(occ, resolution)
    if start_pose is None:
        # the free cell farthest from every obstacle (walls and posts) and the border
        free = ~np.pad(all_obstacles, 1, constant_values=True)
        dist = ndimage.distance_transform_edt(free)[1:-1, 1:-1]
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

#: map_server's modes (``mode:`` in the yaml; default trinary).
ROS_MODES = ("trinary", "scale", "raw")
#: nav_msgs/OccupancyGrid cell values.
OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN = 0, 100, -1


def _read_channels(path: Path) -> NDArray[np.uint8]:
    """The image as (H, W, C) uint8 channels (C = 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA),
    the way map_server's SDL_image hands them over; palette images are expanded."""
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError as exc:  # pragma: no cover - pillow is a dependency
        raise MapError("reading map images needs pillow") from exc
    try:
        with Image.open(path) as img:
            mode = img.mode
            if mode == "P":
                img = img.convert("RGBA" if "transparency" in img.info else "RGB")
            elif mode == "1":
                img = img.convert("L")
            elif mode in ("I;16", "I;16B", "I;16L", "I"):
                # 16-bit grey (some map_saver variants): scale to 8 bits
                arr = np.asarray(img, dtype=np.float64)
                top = 65535.0 if mode.startswith("I;16") or arr.max() > 255 else 255.0
                return np.round(arr * (255.0 / top)).astype(np.uint8)[:, :, None]
            elif mode not in ("L", "LA", "RGB", "RGBA"):
                raise MapError(f"{path}: unsupported image mode {mode!r} (expected grey, grey "
                               "+ alpha, RGB or RGBA)")
            arr = np.asarray(img, dtype=np.uint8)
    except (UnidentifiedImageError, OSError, ValueError) as exc:
        raise MapError(f"{path}: not a readable image ({exc})") from exc
    return arr[:, :, None] if arr.ndim == 2 else arr


def ros_occupancy(
    channels: NDArray[np.uint8],
    mode: str = "trinary",
    negate: bool = False,
    occupied_thresh: float = 0.65,
    free_thresh: float = 0.196,
) -> NDArray[np.int16]:
    """map_server's pixel interpretation: (H, W[, C]) image -> nav_msgs/OccupancyGrid values.

    As ROS map_server's ``loadMapFromFile`` (row 0 stays the image's top row here):
    ``color_avg`` is the mean of the channels (in trinary mode, or without alpha, of all
    channels, alpha included; otherwise of the colour channels), ``255 - color_avg`` with
    ``negate``; then

    * ``raw``: the value is ``color_avg`` itself; as nav_msgs/OccupancyGrid stores int8,
      0..100 are occupancy percentages and anything above 100 is unknown (-1; the usual
      255);
    * otherwise ``p = (255 - color_avg) / 255``: ``p > occupied_thresh`` is occupied (100),
      ``p < free_thresh`` free (0); in between, ``trinary`` gives unknown (-1), and
      ``scale`` gives ``99 (p - free_thresh) / (occupied_thresh - free_thresh)``, or
      unknown where the pixel's alpha is 0.

    Returns int16 values in {-1} and 0..100.
    """
    if mode not in ROS_MODES:
        raise MapError(f"unknown map_server mode {mode!r} (expected one of {ROS_MODES})")
    img = np.asarray(channels)
    if img.ndim == 2:
        img = img[:, :, None]
    n = img.shape[2]
    has_alpha = n in (2, 4)
    avg_n = n if (mode == "trinary" or not has_alpha) else n - 1
    color = img[:, :, :avg_n].astype(np.float64).mean(axis=2)
    alpha = img[:, :, n - 1] if n > 1 else np.full(color.shape, 255, dtype=np.uint8)
    if negate:
        color = 255.0 - color
    out = np.full(color.shape, OCC_UNKNOWN, dtype=np.int16)
    if mode == "raw":
        v = np.floor(color).astype(np.int16)
        ok = v <= OCC_OCCUPIED
        out[ok] = v[ok]
        return out
    p = (255.0 - color) / 255.0
    occupied = p > occupied_thresh
    free = p < free_thresh
    out[occupied] = OCC_OCCUPIED
    out[free] = OCC_FREE
    if mode == "scale":
        mid = ~occupied & ~free & (alpha >= 1)
        out[mid] = (99.0 * (p[mid] - free_thresh) / (occupied_thresh - free_thresh)).astype(
            np.int16)
    return out


def load_ros_map(
    path: str | Path,
    start_pose: tuple[float, float, float] | None = None,
    *,
    unknown_is_obstacle: bool = True,
    obstacle_percent: int = 50,
    detect_landmarks: bool = True,
) -> MapSpec:
    """Load a ROS ``map_server`` map: a ``.yaml`` file naming a ``.pgm`` (or PNG) image.

    Keys as map_server reads them: ``image`` (absolute, or relative to the yaml's folder;
    ``~`` expanded), ``resolution`` (m/px), ``origin`` ``[x, y, yaw]``,
    ``occupied_thresh``, ``free_thresh``, ``negate`` (0/1, default 0), ``mode``
    (``trinary`` default, ``scale``, ``raw``). Each pixel becomes an occupancy value as
    map_server computes it (:func:`ros_occupancy`); a cell is an obstacle of the world
    when its value is at least ``obstacle_percent`` (only ``scale`` and ``raw`` give values
    other than 0 and 100), and, with ``unknown_is_obstacle`` (default), when it is
    unknown (-1), so the robot never drives into space the map does not show; without it
    unknown cells are free. The world frame puts the image's lower-left corner at (0, 0);
    the ROS origin (the world pose of that corner) is kept in ``meta["ros_origin"]``, the
    mode in ``meta["ros_mode"]``, the cell counts in ``meta["ros_cells"]``. A non-zero
    origin yaw is rejected.

    Raises:
        MapError: missing yaml or image (the message names both), unreadable file, a
            missing or bad key, no free cell.
    """
    try:
        import yaml
    except ImportError as exc:  # pragma: no cover - pyyaml is a dependency
        raise MapError("reading ROS maps needs pyyaml") from exc
    p = Path(path).expanduser()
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
    if mode not in ROS_MODES:
        raise MapError(f"{p}: unknown mode {mode!r} (expected trinary, scale or raw)")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise MapError(f"{p}: negate must be 0 or 1, got {negate!r}")
    if not isinstance(obstacle_percent, (int, np.integer)) or not 1 <= obstacle_percent <= 100:
        raise MapError(f"obstacle_percent must be an integer in 1..100, got {obstacle_percent!r}")
    image = meta["image"]
    if not isinstance(image, str) or not image:
        raise MapError(f"{p}: image must be a file name, got {image!r}")
    image_path = Path(image).expanduser()
    if not image_path.is_absolute():
        image_path = p.parent / image_path
    if not image_path.is_file():
        raise MapError(
            f"{p}: its image {image!r} was not found (looked for {image_path.resolve()})")
    values = ros_occupancy(_read_channels(image_path), mode, bool(negate), occ_t, free_t)
    unknown = values == OCC_UNKNOWN
    occ = values >= int(obstacle_percent)
    if unknown_is_obstacle:
        occ |= unknown
    if occ.all():
        raise MapError(f"{p}: the map has no free cell")
    spec = occupancy_to_map(occ, res, p.stem, start_pose=start_pose,
                            detect_landmarks=detect_landmarks)
    spec.meta["ros_origin"] = tuple(origin)
    spec.meta["ros_mode"] = mode
    spec.meta["ros_cells"] = {
        "free": int(np.count_nonzero(values == OCC_FREE)),
        "occupied": int(np.count_nonzero(values == OCC_OCCUPIED)),
        "unknown": int(np.count_nonzero(unknown)),
        "partial": int(np.count_nonzero((values > OCC_FREE) & (values < OCC_OCCUPIED))),
    }
    return spec


def save_ros_map(
    spec: MapSpec, path: str | Path, resolution: float = 0.05, image: str | None = None
) -> Path:
    """Write ``spec`` as a ROS ``map_server`` map: ``path`` (yaml) and a PGM beside it.

    Walls and landmarks are rasterised at ``resolution`` (m/px, :func:`acslam_gym.coverage.
    rasterise_obstacles`): obstacles black (0), free space white (254, as map_saver
    writes), trinary mode, ``occupied_thresh`` 0.65, ``free_thresh`` 0.196, origin (0, 0,
    0). ``image`` names the PGM (default: the yaml's stem + ``.pgm``, written relative).
    Returns the yaml's path. :func:`load_ros_map` reads it back.
    """
    from PIL import Image

    from acslam_gym.coverage import rasterise_obstacles

    if not (isinstance(resolution, (int, float)) and np.isfinite(resolution) and resolution > 0):
        raise MapError(f"resolution must be a positive number of m/px, got {resolution!r}")
    p = Path(path)
    if p.suffix.lower() not in (".yaml", ".yml"):
        raise MapError(f"{p}: the map file must end in .yaml or .yml")
    blocked = rasterise_obstacles(spec, float(resolution))[::-1]  # row 0 = top of the image
    pixels = np.where(blocked, 0, 254).astype(np.uint8)
    name = image if image is not None else p.stem + ".pgm"
    img_path = Path(name) if Path(name).is_absolute() else p.parent / name
    Image.fromarray(pixels).save(img_path)  # uint8 (H, W): 8-bit grey
    p.write_text(
        f"image: {name}\nresolution: {float(resolution)!r}\norigin: [0.0, 0.0, 0.0]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    )
    return p
