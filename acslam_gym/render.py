"""Rendering (pygame-ce, imported lazily): a world, the robot, its scan, and the overlay layers
that the env's layers (the SLAM filter, the frontier-choice env) and a policy publish.

The overlay protocol
--------------------
What a producer wants drawn is an :class:`Overlay`: a dataclass of optional drawable layers
in world coordinates (metres). A producer is any object with a ``render_overlay()`` method
returning an :class:`Overlay` (or ``None`` for nothing): the :class:`OverlaySource`
protocol. An env that renders (``ACSLAMSensors-v0`` and everything built on it) keeps a list
of sources and, on every frame, asks each for its overlay and merges them
(:func:`merge_overlays`: later sources fill or replace the layers they set; ``status``
entries and ``text`` lines accumulate). The env's own layers register themselves (the SLAM
wrapper: particles, estimate, landmark ellipses; the frontier-choice env: frontiers, slot
numbers, goal); a policy is attached with the documented hook :func:`attach_overlay`::

    env = gym.make("ACSLAMExplore-v0", render_mode="rgb_array")
    explorer = FrontierExplorer.for_env(env)
    attach_overlay(env, explorer)       # or explorer.attach_overlay(env)
    frame = env.render()                # the explorer's frontiers, goal, path, field

Sources are pulled only when a frame is drawn, so nothing is computed without rendering.

The frame
---------
The map on the left, scaled to fit; on the right a panel with the status line (step,
simulated time, coverage, pose error, particle count, ESS, whatever the sources report)
and a legend of the layers drawn in this frame. The frame size is fixed per renderer
(``size=(W, H)``), so procedural maps of different extents give frames of one size.
Colours are the Okabe-Ito palette (distinguishable with the common colour-vision
deficiencies): the true robot blue and its path reddish purple; the estimate vermillion
(pose outline, path, a plus at each landmark mean with its 2-sigma covariance ellipse);
particles bluish green; frontiers sky blue, the goal yellow, the planned path black dashes;
true posts grey. Estimated landmarks and frontiers never share a colour.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields
from dataclasses import field as _dc_field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .maps.spec import MapSpec

# Okabe & Ito (2008), "Color Universal Design": eight colours told apart with the common
# colour-vision deficiencies.
OKABE_ITO: dict[str, tuple[int, int, int]] = {
    "black": (0, 0, 0),
    "orange": (230, 159, 0),
    "sky_blue": (86, 180, 233),
    "bluish_green": (0, 158, 115),
    "yellow": (240, 228, 66),
    "blue": (0, 114, 178),
    "vermillion": (213, 94, 0),
    "reddish_purple": (204, 121, 167),
}


def _tint(c: tuple[int, int, int], t: float) -> tuple[int, int, int]:
    """``c`` blended towards white by ``t`` in [0, 1]."""
    return tuple(int(round(x + t * (255 - x))) for x in c)  # type: ignore[return-value]


BACKGROUND = (255, 255, 255)
UNSEEN = (232, 232, 232)
PANEL = (248, 248, 248)
WALL = (20, 20, 20)
LANDMARK = (110, 110, 110)
ROBOT = OKABE_ITO["blue"]
BEAM = _tint(OKABE_ITO["sky_blue"], 0.6)
TRUE_PATH = OKABE_ITO["reddish_purple"]
EST = OKABE_ITO["vermillion"]
EST_PATH = EST
EST_LANDMARK = EST
PARTICLE = OKABE_ITO["bluish_green"]
FRONTIER = OKABE_ITO["sky_blue"]
GOAL = OKABE_ITO["yellow"]
PLAN = OKABE_ITO["black"]
FIELD = (90, 90, 90)
BLACKLIST = OKABE_ITO["black"]
TEXT = OKABE_ITO["black"]

#: Half-axes of the landmark ellipses in standard deviations (2: 86 % of a 2-D Gaussian).
ELLIPSE_SIGMA = 2.0
#: Default frame size (W, H) in pixels when neither a size nor a scale is given.
DEFAULT_SIZE = (960, 640)
_ELLIPSE_POINTS = 28


# ------------------------------------------------------------------------- the protocol
@dataclass
class Overlay:
    """Drawable layers, all optional, world coordinates in metres.

    Attributes:
        particles: (M, 3) particle poses (bluish-green oriented marks).
        est_pose: (3,) the estimated pose (vermillion outline of the robot).
        est_path: (T, 2) the estimated path (vermillion line; the true path is purple).
        est_landmarks: (K, 2) estimated landmark means (vermillion plus signs).
        est_landmark_covs: (K, 2, 2) their covariances, drawn as :data:`ELLIPSE_SIGMA`
            ellipses.
        frontiers: (N, 2) kept frontiers (sky-blue dots).
        slots: (S, 2) frontier-choice slot positions, numbered 0..S-1 in the frame;
            ``slot_mask`` (S,) marks the valid ones (others are skipped).
        goal: (2,) the chosen goal (yellow disc).
        path: (P, 2) the planned path (black dashes); ``waypoint`` (2,) the point the
            controller aims at (black ring).
        blacklist: (Q, 2) given-up frontiers (black crosses).
        field: (F, 4) rows ``x, y, dx, dy`` of potential-field vectors (grey arrows, Fig. 18:
            length grows as the square root of the magnitude's share of the largest).
        status: label -> value entries of the status line (e.g. ``{"ESS": "31.2"}``).
        text: extra lines printed under the status.
    """

    particles: ArrayLike | None = None
    est_pose: ArrayLike | None = None
    est_path: ArrayLike | None = None
    est_landmarks: ArrayLike | None = None
    est_landmark_covs: ArrayLike | None = None
    frontiers: ArrayLike | None = None
    slots: ArrayLike | None = None
    slot_mask: ArrayLike | None = None
    goal: ArrayLike | None = None
    path: ArrayLike | None = None
    waypoint: ArrayLike | None = None
    blacklist: ArrayLike | None = None
    field: ArrayLike | None = None
    status: dict[str, str] = _dc_field(default_factory=dict)
    text: list[str] = _dc_field(default_factory=list)


_ARRAY_LAYERS = tuple(f.name for f in fields(Overlay) if f.name not in ("status", "text"))


@runtime_checkable
class OverlaySource(Protocol):
    """Anything that wants something drawn: ``render_overlay()`` returns its layers."""

    def render_overlay(self) -> Overlay | None: ...


def merge_overlays(overlays: Iterable[Overlay | None]) -> Overlay:
    """One :class:`Overlay` from several, in order: an array layer set by a later overlay
    replaces an earlier one, ``status`` entries are updated and ``text`` lines appended."""
    out = Overlay()
    for ov in overlays:
        if ov is None:
            continue
        if not isinstance(ov, Overlay):
            raise TypeError(f"an overlay source returned {type(ov).__name__}, expected Overlay")
        for name in _ARRAY_LAYERS:
            value = getattr(ov, name)
            if value is not None:
                setattr(out, name, value)
        out.status.update(ov.status)
        out.text.extend(ov.text)
    return out


def attach_overlay(env: Any, source: OverlaySource) -> None:
    """Draw ``source``'s :meth:`~OverlaySource.render_overlay` in every frame of ``env``
    (the documented hook for a policy). ``env`` may be wrapped; the base env (or the
    frontier-choice env) holds the list. :func:`detach_overlay` removes it."""
    if not callable(getattr(source, "render_overlay", None)):
        raise TypeError(f"{type(source).__name__} has no render_overlay() method")
    base = getattr(env, "unwrapped", env)
    add = getattr(base, "add_overlay_source", None)
    if add is None:
        raise TypeError(f"{type(base).__name__} does not render overlays (no add_overlay_source)")
    add(source)


def detach_overlay(env: Any, source: OverlaySource) -> None:
    """Stop drawing ``source`` in ``env``'s frames (no error if it was not attached)."""
    base = getattr(env, "unwrapped", env)
    remove = getattr(base, "remove_overlay_source", None)
    if remove is not None:
        remove(source)


class OverlaySources:
    """The ordered list of sources an env draws (what ``add_overlay_source`` manages)."""

    def __init__(self) -> None:
        self._items: list[OverlaySource] = []

    def add(self, source: OverlaySource) -> None:
        if not callable(getattr(source, "render_overlay", None)):
            raise TypeError(f"{type(source).__name__} has no render_overlay() method")
        if not any(s is source for s in self._items):
            self._items.append(source)

    def remove(self, source: OverlaySource) -> None:
        self._items = [s for s in self._items if s is not source]

    def __iter__(self):
        return iter(tuple(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def collect(self, first: Overlay | None = None) -> Overlay:
        """``first`` (the env's own layer) merged with every source's overlay."""
        return merge_overlays([first, *(s.render_overlay() for s in self._items)])


def validate_render_size(size: Any) -> tuple[int, int] | None:
    """``None`` or a ``(W, H)`` pair of integers >= 200 (else ``ValueError``)."""
    if size is None:
        return None
    try:
        w, h = size
        ok = int(w) == w and int(h) == h and w >= 200 and h >= 200
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(
            f"render_size must be (width, height) in pixels, each >= 200, got {size!r}")
    return int(w), int(h)


def default_render_size(spec: MapSpec, pixels_per_m: float = 120.0,
                        max_size: tuple[int, int] = (1280, 800)) -> tuple[int, int]:
    """The frame size for ``spec`` at ``pixels_per_m``, with the panel, capped at
    ``max_size`` (the map is then scaled down to fit). Envs take it once, from the map they
    are built with, and keep it for every later (procedural) map. Both sides are multiples
    of 16 (what video encoders take as is)."""
    w, h = spec.size
    panel = _panel_width(max_size[0])
    width = min(max_size[0], int(w * pixels_per_m) + 20 + panel)
    height = min(max_size[1], max(int(h * pixels_per_m) + 20, 360))
    scale = min((width - panel - 20) / max(w, 1e-9), (height - 20) / max(h, 1e-9))
    width = int(w * scale) + 20 + panel
    # multiples of 16: video encoders (H.264 macro blocks) take them without resizing
    return max(16 * (width // 16), 400), max(16 * (height // 16), 368)


def _panel_width(width: int) -> int:
    return int(min(300, max(170, 0.24 * width)))


def import_pygame():
    """Import pygame (pygame-ce) or raise gymnasium's DependencyNotInstalled."""
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - pygame-ce is a dependency
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            'pygame-ce is not installed, run `pip install "acslam-gym"` (it depends on pygame-ce)'
        ) from exc
    return pygame


def ellipse_points(mean: ArrayLike, cov: ArrayLike, n_sigma: float = ELLIPSE_SIGMA,
                   n: int = _ELLIPSE_POINTS) -> NDArray[np.float64]:
    """(K, n, 2) outline points of the ``n_sigma`` ellipses of K 2-D Gaussians (means (K, 2),
    covariances (K, 2, 2)): ``mean + n_sigma * V sqrt(L) [cos t, sin t]`` with ``cov = V L V^T``.
    A covariance that is not symmetric positive semi-definite is clipped at zero eigenvalues."""
    mu = np.asarray(mean, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(cov, dtype=np.float64).reshape(-1, 2, 2)
    if len(mu) != len(c):
        raise ValueError(f"{len(mu)} means but {len(c)} covariances")
    sym = 0.5 * (c + np.transpose(c, (0, 2, 1)))
    vals, vecs = np.linalg.eigh(sym)
    axes = n_sigma * np.sqrt(np.clip(vals, 0.0, None))  # (K, 2)
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    unit = np.stack([np.cos(t), np.sin(t)], axis=1)  # (n, 2)
    local = unit[None, :, :] * axes[:, None, :]  # (K, n, 2)
    return mu[:, None, :] + np.einsum("kij,knj->kni", vecs, local)


# ------------------------------------------------------------------------- the renderer
class SceneRenderer:
    """Draws a scene onto a pygame Surface of a fixed ``size`` (W, H) pixels.

    Args:
        spec: the map.
        size: frame size (W, H); default :func:`default_render_size` of ``spec``.
        pixels_per_m: scale used for the default size (ignored when ``size`` is given).
        margin_px: margin around the map.

    Attributes:
        size: the frame size (W, H).
        ppm: pixels per metre of the map area.
        panel_rect: (x, y, w, h) of the status / legend panel.
        legend_rect: (x, y, w, h) of the legend box of the last frame.
        legend: (label, colour) of each legend entry of the last frame.
        labels: (text, (x, y, w, h)) of every slot number drawn in the last frame.
    """

    def __init__(self, spec: MapSpec, size: tuple[int, int] | None = None,
                 pixels_per_m: float = 120.0, margin_px: int = 10) -> None:
        self.spec = spec
        self.margin = int(margin_px)
        size = validate_render_size(size) or default_render_size(spec, pixels_per_m)
        self.size = size
        W, H = size
        pw = _panel_width(W)
        self.panel_rect = (W - pw, 0, pw, H)
        aw, ah = W - pw - 2 * self.margin, H - 2 * self.margin
        w, h = spec.size
        self.ppm = float(min(aw / max(w, 1e-9), ah / max(h, 1e-9)))
        # the map is centred in its area
        self._ox = self.margin + 0.5 * (aw - w * self.ppm)
        self._oy = self.margin + 0.5 * (ah - h * self.ppm)
        self.pygame = import_pygame()
        self.surface = self.pygame.Surface(self.size)
        self._static = None
        self._fonts: dict[int, Any] = {}
        self.font_px = int(max(14, min(24, H / 30)))
        self.legend_rect = (0, 0, 0, 0)
        self.legend: list[tuple[str, tuple[int, int, int]]] = []
        self.labels: list[tuple[str, tuple[int, int, int, int]]] = []

    # -- geometry --------------------------------------------------------------------
    def to_px(self, xy: ArrayLike) -> NDArray[np.int64]:
        """World (x, y) metres -> pixel coordinates (y down)."""
        xy = np.asarray(xy, dtype=np.float64)
        px = np.empty(xy.shape)
        px[..., 0] = self._ox + xy[..., 0] * self.ppm
        px[..., 1] = self._oy + (self.spec.size[1] - xy[..., 1]) * self.ppm
        return np.rint(px).astype(np.int64)

    def _px(self, metres: float, lo: int = 1) -> int:
        return max(lo, int(round(metres * self.ppm)))

    def _font(self, px: int):
        pg = self.pygame
        if px not in self._fonts:
            if not pg.font.get_init():
                pg.font.init()
            f = pg.font.Font(None, px)
            self._fonts[px] = f
        return self._fonts[px]

    def _draw_static(self) -> None:
        pg = self.pygame
        surf = pg.Surface(self.size)
        surf.fill(BACKGROUND)
        wall_w = max(2, self._px(0.025))
        for x0, y0, x1, y1 in self.spec.walls:
            a, b = self.to_px(np.array([[x0, y0], [x1, y1]]))
            pg.draw.line(surf, WALL, a, b, wall_w)
        for x, y, r in self.spec.landmarks:
            c = self.to_px(np.array([x, y]))
            pg.draw.circle(surf, LANDMARK, c, max(2, self._px(r)))
        self._static = surf

    # -- the frame -------------------------------------------------------------------
    def draw(
        self,
        pose: ArrayLike,
        scan: ArrayLike | None = None,
        beam_angles: ArrayLike | None = None,
        robot_radius: float = 0.25,
        true_path: ArrayLike | None = None,
        seen: NDArray[np.bool_] | None = None,
        seen_resolution: float | None = None,
        overlay: Overlay | None = None,
    ):
        """Draw the frame (map, robot, scan, ``overlay``, status and legend); returns the
        Surface."""
        pg = self.pygame
        if overlay is not None and not isinstance(overlay, Overlay):
            raise TypeError(f"overlay must be an acslam_gym.render.Overlay, got "
                            f"{type(overlay).__name__}")
        ov = overlay or Overlay()
        pose = np.asarray(pose, dtype=np.float64)
        if self._static is None:
            self._draw_static()
        surf = self.surface
        surf.blit(self._static, (0, 0))
        legend: list[tuple[str, tuple[int, int, int], str]] = []
        if seen is not None and seen_resolution:
            self._draw_unseen(surf, seen, seen_resolution)
            legend.append(("unseen", UNSEEN, "box"))
        legend.append(("wall / true post", WALL, "line"))
        if scan is not None and beam_angles is not None:
            scan = np.asarray(scan, dtype=np.float64)
            a = pose[2] + np.asarray(beam_angles)
            ends = pose[:2] + scan[:, None] * np.column_stack([np.cos(a), np.sin(a)])
            o = self.to_px(pose[:2])
            for e in self.to_px(ends[::3]):
                pg.draw.line(surf, BEAM, o, e, 1)
            legend.append(("laser scan", BEAM, "line"))
        if true_path is not None and len(true_path) > 1:
            pg.draw.lines(surf, TRUE_PATH, False, self.to_px(true_path).tolist(), 2)
            legend.append(("true path", TRUE_PATH, "line"))
        if _n(ov.est_path) > 1:
            pg.draw.lines(surf, EST_PATH, False, self.to_px(ov.est_path).tolist(), 2)
        if _n(ov.field):
            self._draw_field(surf, np.asarray(ov.field, dtype=np.float64).reshape(-1, 4))
            legend.append(("potential field", FIELD, "arrow"))
        if _n(ov.path) > 1:
            self._dashed(surf, PLAN, self.to_px(np.asarray(ov.path, dtype=np.float64)), 2)
            legend.append(("planned path", PLAN, "dash"))
        if _n(ov.blacklist):
            s = max(4, self._px(0.05))
            for c in self.to_px(np.asarray(ov.blacklist).reshape(-1, 2)):
                pg.draw.line(surf, BLACKLIST, c - s, c + s, 2)
                pg.draw.line(surf, BLACKLIST, (c[0] - s, c[1] + s), (c[0] + s, c[1] - s), 2)
            legend.append(("given-up frontier", BLACKLIST, "cross"))
        if ov.est_landmarks is not None:
            self._draw_landmarks(surf, ov)
            legend.append(("estimated landmark", EST_LANDMARK, "plus"))
            if ov.est_landmark_covs is not None:
                legend.append((f"{ELLIPSE_SIGMA:g}-sigma ellipse", EST_LANDMARK, "ellipse"))
        if ov.frontiers is not None:
            r = max(4, self._px(0.05))
            for c in self.to_px(np.asarray(ov.frontiers).reshape(-1, 2)):
                pg.draw.circle(surf, FRONTIER, c, r)
                pg.draw.circle(surf, WALL, c, r, 1)
            legend.append(("frontier", FRONTIER, "dot"))
        if ov.goal is not None:
            c = self.to_px(np.asarray(ov.goal, dtype=np.float64))
            r = max(6, self._px(0.09))
            pg.draw.circle(surf, GOAL, c, r)
            pg.draw.circle(surf, WALL, c, r, 2)
            legend.append(("goal", GOAL, "dot"))
        if ov.waypoint is not None:
            pg.draw.circle(surf, PLAN, self.to_px(np.asarray(ov.waypoint)), max(4, self._px(0.05)),
                           2)
        self._draw_robot(surf, pose, robot_radius, ROBOT)
        legend.append(("robot (true)", ROBOT, "dot"))
        if ov.est_pose is not None:
            self._draw_robot(surf, np.asarray(ov.est_pose, dtype=np.float64), robot_radius, EST,
                             width=2)
            legend.append(("estimate (pose, path)", EST, "ring"))
        if _n(ov.particles):
            self._draw_particles(surf, np.asarray(ov.particles, dtype=np.float64).reshape(-1, 3))
            legend.append(("particles", PARTICLE, "particle"))
        self.labels = []
        if ov.slots is not None:
            self._draw_slots(surf, ov)
        self._draw_panel(surf, ov, legend)
        return surf

    def _draw_landmarks(self, surf, ov: Overlay) -> None:
        """A plus at each estimated mean, its covariance ellipse around it."""
        pg = self.pygame
        means = np.asarray(ov.est_landmarks, dtype=np.float64).reshape(-1, 2)
        if ov.est_landmark_covs is not None and len(means):
            pts = ellipse_points(means, ov.est_landmark_covs)
            for ring in self.to_px(pts):
                pg.draw.lines(surf, EST_LANDMARK, True, ring.tolist(), 2)
        s = max(5, self._px(0.06))
        for c in self.to_px(means):
            pg.draw.line(surf, EST_LANDMARK, (c[0] - s, c[1]), (c[0] + s, c[1]), 2)
            pg.draw.line(surf, EST_LANDMARK, (c[0], c[1] - s), (c[0], c[1] + s), 2)

    def _dashed(self, surf, colour, pts: NDArray[np.int64], width: int, dash: int = 8) -> None:
        """A polyline drawn as dashes of ``dash`` pixels (the planned path)."""
        pg = self.pygame
        on = True
        left = float(dash)
        for a, b in zip(pts[:-1].astype(float), pts[1:].astype(float), strict=True):
            seg = float(np.hypot(*(b - a)))
            pos = 0.0
            while pos < seg:
                step = min(left, seg - pos)
                if on:
                    p0 = a + (b - a) * (pos / seg)
                    p1 = a + (b - a) * ((pos + step) / seg)
                    pg.draw.line(surf, colour, p0, p1, width)
                pos += step
                left -= step
                if left <= 0:
                    on, left = not on, float(dash)

    def _draw_particles(self, surf, p: NDArray[np.float64]) -> None:
        """Each particle as a dot with a heading tick (0.12 m, at least 6 px)."""
        pg = self.pygame
        length = max(6.0, 0.12 * self.ppm) / self.ppm
        tips = p[:, :2] + length * np.column_stack([np.cos(p[:, 2]), np.sin(p[:, 2])])
        r = max(2, self._px(0.018))
        for a, b in zip(self.to_px(p[:, :2]), self.to_px(tips), strict=True):
            pg.draw.line(surf, PARTICLE, a, b, 2)
            pg.draw.circle(surf, PARTICLE, a, r)

    def _draw_slots(self, surf, ov: Overlay) -> None:
        """Number each valid slot next to its frontier (white box, black digits)."""
        pg = self.pygame
        slots = np.asarray(ov.slots, dtype=np.float64).reshape(-1, 2)
        mask = (np.ones(len(slots), bool) if ov.slot_mask is None
                else np.asarray(ov.slot_mask).astype(bool).reshape(-1))
        font = self._font(self.font_px)
        off = max(6, self._px(0.06))
        for k, (c, ok) in enumerate(zip(self.to_px(slots), mask, strict=True)):
            if not ok:
                continue
            img = font.render(str(k), True, TEXT)
            w, h = img.get_width() + 4, img.get_height() + 2
            x = int(min(max(c[0] + off, 0), self.panel_rect[0] - w))
            y = int(min(max(c[1] - off - h, 0), self.size[1] - h))
            pg.draw.rect(surf, BACKGROUND, (x, y, w, h))
            pg.draw.rect(surf, WALL, (x, y, w, h), 1)
            surf.blit(img, (x + 2, y + 1))
            self.labels.append((str(k), (x, y, w, h)))

    def _draw_panel(self, surf, ov: Overlay, legend) -> None:
        pg = self.pygame
        x0, y0, pw, ph = self.panel_rect
        pg.draw.rect(surf, PANEL, self.panel_rect)
        pg.draw.line(surf, WALL, (x0, 0), (x0, ph), 1)
        font = self._font(self.font_px)
        small = self._font(max(12, self.font_px - 3))
        pad = 8
        y = pad
        lines = [f"{k} {v}" for k, v in ov.status.items()] + [str(t) for t in ov.text]
        for line in lines:
            for part in _wrap(line, font, pw - 2 * pad):
                surf.blit(font.render(part, True, TEXT), (x0 + pad, y))
                y += font.get_linesize()
        y += pad
        # legend box
        sw = max(14, self.font_px)
        row = max(small.get_linesize(), sw) + 3
        top = y
        ly = top + pad
        self.legend = []
        for label, colour, kind in legend:
            if ly + row > ph - pad:
                break
            self._swatch(surf, kind, colour, (x0 + pad + 4, ly, sw, sw))
            surf.blit(small.render(label, True, TEXT), (x0 + pad + 10 + sw, ly + 1))
            self.legend.append((label, colour))
            ly += row
        self.legend_rect = (x0 + pad - 2, top, pw - 2 * pad + 4, ly - top + pad // 2)
        pg.draw.rect(surf, WALL, self.legend_rect, 1)

    def _swatch(self, surf, kind: str, colour, rect) -> None:
        pg = self.pygame
        x, y, w, h = rect
        cx, cy = x + w // 2, y + h // 2
        if kind == "box":
            pg.draw.rect(surf, colour, rect)
            pg.draw.rect(surf, WALL, rect, 1)
        elif kind == "line":
            pg.draw.line(surf, colour, (x, cy), (x + w, cy), 3)
        elif kind == "arrow":
            pg.draw.line(surf, colour, (x, cy), (x + w - 4, cy), 2)
            pg.draw.polygon(surf, colour, [(x + w, cy), (x + w - 6, cy - 4), (x + w - 6, cy + 4)])
        elif kind == "cross":
            pg.draw.line(surf, colour, (x + 2, y + 2), (x + w - 2, y + h - 2), 2)
            pg.draw.line(surf, colour, (x + 2, y + h - 2), (x + w - 2, y + 2), 2)
        elif kind == "dash":
            pg.draw.line(surf, colour, (x, cy), (x + w // 3, cy), 2)
            pg.draw.line(surf, colour, (x + 2 * w // 3, cy), (x + w, cy), 2)
        elif kind == "plus":
            pg.draw.line(surf, colour, (x + 2, cy), (x + w - 2, cy), 2)
            pg.draw.line(surf, colour, (cx, y + 2), (cx, y + h - 2), 2)
        elif kind == "ring":
            pg.draw.circle(surf, colour, (cx, cy), w // 2, 2)
        elif kind == "ellipse":
            pg.draw.ellipse(surf, colour, (x, y + h // 4, w, h // 2), 2)
        elif kind == "particle":
            for dx, dy in ((-4, 3), (0, -3), (4, 2)):
                pg.draw.line(surf, colour, (cx + dx, cy + dy), (cx + dx + 5, cy + dy - 2), 2)
                pg.draw.circle(surf, colour, (cx + dx, cy + dy), 2)
        else:  # "dot"
            pg.draw.circle(surf, colour, (cx, cy), w // 2 - 1)
            pg.draw.circle(surf, WALL, (cx, cy), w // 2 - 1, 1)

    def _draw_field(self, surf, f: NDArray[np.float64]) -> None:
        """Arrows of the potential field (Fig. 18) at rows ``x, y, dx, dy``."""
        pg = self.pygame
        mag = np.hypot(f[:, 2], f[:, 3])
        top = float(mag.max())
        if top <= 1e-12:
            for p in self.to_px(f[:, :2]):
                pg.draw.circle(surf, FIELD, p, 1)
            return
        n = len(f)
        span = np.ptp(f[:, :2], axis=0)
        side = float(np.sqrt(max(span[0], 1e-9) * max(span[1], 1e-9)))
        spacing = side / max(np.sqrt(n) - 1.0, 1.0) if n > 1 else 0.1
        length = 0.9 * spacing * np.sqrt(mag / top)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(mag[:, None] > 1e-12, f[:, 2:4] / mag[:, None], 0.0)
        tail = f[:, :2] - 0.5 * length[:, None] * unit
        head = f[:, :2] + 0.5 * length[:, None] * unit
        normal = np.column_stack([-unit[:, 1], unit[:, 0]])
        barb = 0.3 * length[:, None]
        left = head - barb * unit + 0.5 * barb * normal
        right = head - barb * unit - 0.5 * barb * normal
        for t, h, a, b, m in zip(
            self.to_px(tail), self.to_px(head), self.to_px(left), self.to_px(right), mag,
            strict=True,
        ):
            if m <= 1e-12:
                pg.draw.circle(surf, FIELD, t, 1)
                continue
            pg.draw.line(surf, FIELD, t, h, 1)
            pg.draw.polygon(surf, FIELD, [h, a, b])

    def _draw_unseen(self, surf, seen: NDArray[np.bool_], res: float) -> None:
        pg = self.pygame
        ny, nx = seen.shape
        img = np.where(seen[::-1, :, None], np.array(BACKGROUND), np.array(UNSEEN)).astype(np.uint8)
        cell = pg.surfarray.make_surface(np.ascontiguousarray(img.transpose(1, 0, 2)))
        cell = pg.transform.scale(cell, (max(1, int(round(nx * res * self.ppm))),
                                         max(1, int(round(ny * res * self.ppm)))))
        left = int(round(self._ox))
        top = int(round(self._oy + self.spec.size[1] * self.ppm)) - cell.get_height()
        surf.blit(cell, (left, top), special_flags=pg.BLEND_RGB_MIN)

    def _draw_robot(self, surf, pose, radius, color, width: int = 0) -> None:
        pg = self.pygame
        c = self.to_px(pose[:2])
        pg.draw.circle(surf, color, c, max(4, self._px(radius)), width)
        tip = self.to_px(pose[:2] + radius * np.array([np.cos(pose[2]), np.sin(pose[2])]))
        pg.draw.line(surf, (255, 255, 255) if width == 0 else color, c, tip, 2)

    def to_array(self) -> NDArray[np.uint8]:
        """The current surface as an (H, W, 3) uint8 array."""
        return np.ascontiguousarray(
            np.transpose(self.pygame.surfarray.pixels3d(self.surface), (1, 0, 2))
        ).copy()


def _n(a: ArrayLike | None) -> int:
    return 0 if a is None else len(a)


def _wrap(line: str, font, width: int) -> list[str]:
    """Break ``line`` at spaces into parts no wider than ``width`` pixels."""
    words = line.split(" ")
    out: list[str] = []
    cur = ""
    for w in words:
        cand = w if not cur else f"{cur} {w}"
        if cur and font.size(cand)[0] > width:
            out.append(cur)
            cur = w
        else:
            cur = cand
    out.append(cur)
    return out
