"""Keyboard teleoperation and an interactive viewer for the ``"human"`` render mode.

:class:`KeyboardTeleop` turns pygame keyboard events into the env's normalised action
``(v, omega)`` and into viewer commands; :func:`run_viewer` drives an env with it::

    env = gym.make("ACSLAMExplore-v0", render_mode="human")
    run_viewer(env, KeyboardTeleop())

Keys: arrow keys or W/S (forward / back) and A/D (turn left / right), held; Space pauses
and resumes; N or ``.`` advances one step while paused; Esc or Q (or closing the window)
quits. Shift held drives at full speed, otherwise at ``speed``. The teleop is an overlay
source (:mod:`acslam_gym.render`), so the frame's status line shows its state and a line of
help.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from acslam_gym.render import Overlay, attach_overlay, detach_overlay, import_pygame

HELP = "arrows/WASD drive, shift: full speed, space: pause, n: step, esc/q: quit"


class KeyboardTeleop:
    """Keyboard state -> action ``(v, omega)`` in [-1, 1], plus pause / step / quit.

    Held keys are tracked from ``KEYDOWN`` / ``KEYUP`` events (not from the keyboard's live
    state), so posted events drive it exactly as real key presses do.

    Args:
        speed: the share of the robot's limits used without Shift, in (0, 1].
    """

    def __init__(self, speed: float = 0.6) -> None:
        if not (math.isfinite(speed) and 0.0 < speed <= 1.0):
            raise ValueError(f"speed must be in (0, 1], got {speed!r}")
        self.speed = float(speed)
        self.pg = import_pygame()
        pg = self.pg
        self._forward = {pg.K_UP, pg.K_w}
        self._back = {pg.K_DOWN, pg.K_s}
        self._left = {pg.K_LEFT, pg.K_a}
        self._right = {pg.K_RIGHT, pg.K_d}
        self._step_keys = {pg.K_n, pg.K_PERIOD}
        self._quit_keys = {pg.K_ESCAPE, pg.K_q}
        self._held: set[int] = set()
        self._shift = False
        self.paused = False
        self.quit = False
        self._step_requested = False

    def handle(self, event: Any) -> None:
        """Apply one pygame event."""
        pg = self.pg
        if event.type == pg.QUIT:
            self.quit = True
        elif event.type == pg.KEYDOWN:
            key = event.key
            if key in (pg.K_LSHIFT, pg.K_RSHIFT):
                self._shift = True
            if key in self._quit_keys:
                self.quit = True
            elif key == pg.K_SPACE:
                self.paused = not self.paused
                self._step_requested = False
            elif key in self._step_keys:
                if self.paused:
                    self._step_requested = True
            else:
                self._held.add(key)
        elif event.type == pg.KEYUP:
            if event.key in (pg.K_LSHIFT, pg.K_RSHIFT):
                self._shift = False
            self._held.discard(event.key)

    def poll(self) -> None:
        """Apply every pending pygame event (call once per loop iteration)."""
        for event in self.pg.event.get():
            self.handle(event)

    def action(self) -> np.ndarray:
        """The commanded normalised ``(v, omega)`` (float32, in [-1, 1])."""
        held = self._held
        v = float(bool(held & self._forward)) - float(bool(held & self._back))
        w = float(bool(held & self._left)) - float(bool(held & self._right))
        s = 1.0 if self._shift else self.speed
        return np.array([s * v, s * w], dtype=np.float32)

    def should_step(self) -> bool:
        """True when the env should advance now: running, or paused with a step requested
        (the request is used up)."""
        if self.quit:
            return False
        if not self.paused:
            return True
        if self._step_requested:
            self._step_requested = False
            return True
        return False

    def render_overlay(self) -> Overlay:
        """The viewer's state in the status line, and the key help (overlay protocol)."""
        a = self.action()
        state = "paused (n: step)" if self.paused else "running"
        return Overlay(status={"teleop": state, "command": f"v {a[0]:+.1f} w {a[1]:+.1f}"},
                       text=[HELP])


def run_viewer(
    env: Any,
    teleop: KeyboardTeleop,
    *,
    seed: int | None = None,
    max_frames: int | None = None,
    on_step: Callable[[int, dict[str, Any]], None] | None = None,
) -> int:
    """Drive ``env`` (built with ``render_mode="human"``) from the keyboard until quit.

    Each iteration applies the pending events, then steps the env with
    :meth:`KeyboardTeleop.action` (or, while paused, redraws the frame; the env's
    ``render_fps`` paces both). An episode that ends is reset. ``max_frames`` bounds the
    iterations (for tests and scripted demos); ``on_step(step, info)`` is called after each
    env step. Returns the number of env steps taken.
    """
    if getattr(env, "render_mode", None) != "human":
        raise ValueError(f"run_viewer needs render_mode='human', got {env.render_mode!r}")
    pg = teleop.pg
    if not pg.display.get_init():
        pg.display.init()
    attach_overlay(env, teleop)
    steps = frames = 0
    try:
        env.reset(seed=seed)
        while not teleop.quit and (max_frames is None or frames < max_frames):
            frames += 1
            teleop.poll()
            if teleop.quit:
                break
            if teleop.should_step():
                _, _, terminated, truncated, info = env.step(teleop.action())
                steps += 1
                if on_step is not None:
                    on_step(steps, info)
                if terminated or truncated:
                    env.reset()
            else:
                env.render()
    finally:
        detach_overlay(env, teleop)
    return steps
