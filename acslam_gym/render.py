"""Rendering helpers (pygame-ce, imported lazily): draw a world, a robot, its scan and the
optional overlays that SLAM wrappers and explorer policies publish.

Overlay keys (all optional, world coordinates in metres):
    ``particles`` (M, 3) poses (green dots, drawn over the robot); ``est_pose`` (3,) (grey
    outline); ``est_path`` (T, 2) (grey; the true path is pink); ``est_landmarks`` (K, 2)
    (red rings around the true posts' brown discs); ``frontiers`` (N, 2) kept frontiers
    (red dots); ``goal`` (2,) current goal (green disc); ``blacklist`` (P, 2) given-up
    frontiers (grey crosses); ``path`` (P, 2) planned path (green line); ``waypoint`` (2,)
    the point the attraction aims at (green ring); ``field`` (P, 4) rows ``x, y, dx, dy``
    of potential-field vectors (black arrows, Fig. 18: length grows with the magnitude,
    as the square root of its share of the largest, up to one grid spacing); ``text``
    (list of str) status lines drawn in the top-left corner.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .maps.spec import MapSpec

BACKGROUND = (255, 255, 255)
UNSEEN = (236, 236, 236)
WALL = (20, 20, 20)
LANDMARK = (150, 100, 50)
ROBOT = (30, 90, 220)
BEAM = (120, 160, 255)
TRUE_PATH = (230, 90, 160)
EST_PATH = (120, 120, 120)
PARTICLE = (40, 170, 60)
EST_LANDMARK = (220, 30, 30)
FRONTIER = (220, 30, 30)
GOAL = (20, 180, 40)
FIELD = (0, 0, 0)
BLACKLIST = (110, 110, 110)
PLAN = (20, 150, 40)
TEXT = (0, 0, 0)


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


class SceneRenderer:
    """Draws a scene onto a pygame Surface at ``pixels_per_m``."""

    def __init__(self, spec: MapSpec, pixels_per_m: float = 120.0, margin_px: int = 10) -> None:
        self.spec = spec
        self.ppm = float(pixels_per_m)
        self.margin = int(margin_px)
        w, h = spec.size
        self.size = (int(w * self.ppm) + 2 * margin_px, int(h * self.ppm) + 2 * margin_px)
        self.pygame = import_pygame()
        self.surface = self.pygame.Surface(self.size)
        self._static = None
        self._font = None

    def to_px(self, xy: NDArray[np.float64]) -> NDArray[np.int64]:
        """World (x, y) metres -> pixel coordinates (y down)."""
        xy = np.asarray(xy, dtype=np.float64)
        px = np.empty(xy.shape)
        px[..., 0] = self.margin + xy[..., 0] * self.ppm
        px[..., 1] = self.size[1] - self.margin - xy[..., 1] * self.ppm
        return np.rint(px).astype(np.int64)

    def _draw_static(self) -> None:
        pg = self.pygame
        surf = pg.Surface(self.size)
        surf.fill(BACKGROUND)
        for x0, y0, x1, y1 in self.spec.walls:
            a, b = self.to_px(np.array([[x0, y0], [x1, y1]]))
            pg.draw.line(surf, WALL, a, b, 3)
        for x, y, r in self.spec.landmarks:
            c = self.to_px(np.array([x, y]))
            pg.draw.circle(surf, LANDMARK, c, max(2, int(r * self.ppm)))
            pg.draw.circle(surf, WALL, c, 2)
        self._static = surf

    def draw(
        self,
        pose: NDArray[np.float64],
        scan: NDArray[np.float64] | None = None,
        beam_angles: NDArray[np.float64] | None = None,
        robot_radius: float = 0.25,
        true_path: NDArray[np.float64] | None = None,
        seen: NDArray[np.bool_] | None = None,
        seen_resolution: float | None = None,
        overlay: dict[str, Any] | None = None,
    ):
        """Draw everything; returns the Surface."""
        pg = self.pygame
        if self._static is None:
            self._draw_static()
        surf = self.surface
        surf.blit(self._static, (0, 0))
        if seen is not None and seen_resolution:
            self._draw_unseen(surf, seen, seen_resolution)
        ov = overlay or {}
        if scan is not None and beam_angles is not None:
            a = pose[2] + beam_angles
            ends = pose[:2] + scan[:, None] * np.column_stack([np.cos(a), np.sin(a)])
            o = self.to_px(pose[:2])
            for e in self.to_px(ends[::3]):
                pg.draw.line(surf, BEAM, o, e, 1)
        if true_path is not None and len(true_path) > 1:
            pg.draw.lines(surf, TRUE_PATH, False, self.to_px(true_path).tolist(), 2)
        if "est_path" in ov and len(ov["est_path"]) > 1:
            pg.draw.lines(surf, EST_PATH, False, self.to_px(np.asarray(ov["est_path"])).tolist(), 2)
        if ov.get("field") is not None and len(ov["field"]):
            self._draw_field(surf, np.asarray(ov["field"], dtype=np.float64).reshape(-1, 4))
        if ov.get("path") is not None and len(ov["path"]) > 1:
            pg.draw.lines(surf, PLAN, False, self.to_px(np.asarray(ov["path"])).tolist(), 1)
        if ov.get("blacklist") is not None:
            for c in self.to_px(np.asarray(ov["blacklist"]).reshape(-1, 2)):
                pg.draw.line(surf, BLACKLIST, c - 4, c + 4, 2)
                pg.draw.line(surf, BLACKLIST, (c[0] - 4, c[1] + 4), (c[0] + 4, c[1] - 4), 2)
        if "est_landmarks" in ov:
            for c in self.to_px(np.asarray(ov["est_landmarks"]).reshape(-1, 2)):
                pg.draw.circle(surf, EST_LANDMARK, c, 7, 2)
        if "frontiers" in ov:
            for c in self.to_px(np.asarray(ov["frontiers"]).reshape(-1, 2)):
                pg.draw.circle(surf, FRONTIER, c, 4)
        if ov.get("goal") is not None:
            pg.draw.circle(surf, GOAL, self.to_px(np.asarray(ov["goal"])), 7)
        if ov.get("waypoint") is not None:
            pg.draw.circle(surf, GOAL, self.to_px(np.asarray(ov["waypoint"])), 4, 1)
        self._draw_robot(surf, pose, robot_radius, ROBOT)
        if ov.get("est_pose") is not None:
            self._draw_robot(surf, np.asarray(ov["est_pose"]), robot_radius, EST_PATH, width=2)
        if ov.get("particles") is not None and len(ov["particles"]):
            for p in self.to_px(np.asarray(ov["particles"])[:, :2]):
                pg.draw.circle(surf, PARTICLE, p, 2)
        if ov.get("text"):
            self._draw_text(surf, [str(t) for t in ov["text"]])
        return surf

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

    def _draw_text(self, surf, lines: list[str]) -> None:
        pg = self.pygame
        if self._font is None:
            if not pg.font.get_init():
                pg.font.init()
            self._font = pg.font.Font(None, 22)
            self._font.set_bold(True)
        imgs = [self._font.render(line, True, TEXT) for line in lines]
        if not imgs:
            return
        w = max(i.get_width() for i in imgs) + 6
        h = sum(i.get_height() + 1 for i in imgs) + 3
        box = pg.Surface((w, h), pg.SRCALPHA)
        box.fill((255, 255, 255, 190))  # keep the text legible over the map
        surf.blit(box, (self.margin + 1, self.margin + 1))
        y = self.margin + 2
        for img in imgs:
            surf.blit(img, (self.margin + 4, y))
            y += img.get_height() + 1

    def _draw_unseen(self, surf, seen: NDArray[np.bool_], res: float) -> None:
        pg = self.pygame
        ny, nx = seen.shape
        img = np.where(seen[::-1, :, None], np.array(BACKGROUND), np.array(UNSEEN)).astype(np.uint8)
        cell = pg.surfarray.make_surface(np.ascontiguousarray(img.transpose(1, 0, 2)))
        cell = pg.transform.scale(cell, (int(nx * res * self.ppm), int(ny * res * self.ppm)))
        top = self.size[1] - self.margin - cell.get_height()
        cell.set_alpha(255)
        surf.blit(cell, (self.margin, top), special_flags=pg.BLEND_RGB_MIN)

    def _draw_robot(self, surf, pose, radius, color, width: int = 0) -> None:
        pg = self.pygame
        c = self.to_px(pose[:2])
        pg.draw.circle(surf, color, c, max(3, int(radius * self.ppm)), width)
        tip = self.to_px(pose[:2] + radius * np.array([np.cos(pose[2]), np.sin(pose[2])]))
        pg.draw.line(surf, (255, 255, 255) if width == 0 else color, c, tip, 2)

    def to_array(self) -> NDArray[np.uint8]:
        """The current surface as an (H, W, 3) uint8 array."""
        return np.ascontiguousarray(
            np.transpose(self.pygame.surfarray.pixels3d(self.surface), (1, 0, 2))
        ).copy()
