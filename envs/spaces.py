"""Observation and action spaces shared by the simulated and the real-robot envs."""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

#: Bound (m) on the odometry increment of one step; the env raises if a step exceeds it.
MAX_ODOMETRY_STEP = 1.0


class UniformBox(spaces.Box):
    """A float :class:`gymnasium.spaces.Box` whose :meth:`sample` is one ``uniform`` call.

    When every coordinate has the same finite bounds, :meth:`gymnasium.spaces.Box.sample`
    reduces to ``np_random.uniform(low, high, size=shape)`` cast to the dtype, after a dozen
    mask operations that cost more than an env step's physics; this class draws the same
    values from the same generator without them. Anything else falls back to ``Box``.
    """

    def __init__(
        self,
        low: float,
        high: float,
        shape: tuple[int, ...],
        dtype: type[np.floating] = np.float32,
        seed: int | np.random.Generator | None = None,
    ):
        super().__init__(low, high, shape=shape, dtype=dtype, seed=seed)
        lo, hi = np.unique(self.low), np.unique(self.high)
        scalar = self.dtype.kind == "f" and lo.size == 1 and hi.size == 1
        finite = scalar and bool(np.isfinite(lo[0]) and np.isfinite(hi[0]))
        self._bounds = (float(lo[0]), float(hi[0])) if finite else None

    def sample(self, mask: None = None, probability: None = None) -> np.ndarray:
        if self._bounds is None or mask is not None or probability is not None:
            return super().sample(mask, probability)
        lo, hi = self._bounds
        return self.np_random.uniform(lo, hi, size=self.shape).astype(self.dtype)


def action_space() -> spaces.Box:
    """Normalised (v, omega) in [-1, 1]^2; scaled by the robot's speed limits."""
    return UniformBox(-1.0, 1.0, shape=(2,), dtype=np.float32)


def sensor_observation_space(n_beams: int, max_range: float, max_landmarks: int) -> spaces.Dict:
    """The raw sensor observation: scan, odometry increment, extracted landmarks and a mask."""
    lm_low = np.tile(np.array([0.0, -np.pi], dtype=np.float32), (max_landmarks, 1))
    lm_high = np.tile(np.array([max_range + 1.0, np.pi], dtype=np.float32), (max_landmarks, 1))
    return spaces.Dict(
        {
            "scan": spaces.Box(0.0, float(max_range), shape=(n_beams,), dtype=np.float32),
            "odometry": spaces.Box(
                low=np.array([-MAX_ODOMETRY_STEP, -MAX_ODOMETRY_STEP, -np.pi], dtype=np.float32),
                high=np.array([MAX_ODOMETRY_STEP, MAX_ODOMETRY_STEP, np.pi], dtype=np.float32),
                dtype=np.float32,
            ),
            "landmarks": spaces.Box(lm_low, lm_high, dtype=np.float32),
            "landmark_mask": spaces.Box(0, 1, shape=(max_landmarks,), dtype=np.int8),
        }
    )


def validate_action(action, shape: tuple[int, ...] = (2,)) -> np.ndarray:
    """Return the action as float64, or raise ValueError naming what is wrong with it."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action must be numeric with shape {shape}, got {action!r}") from exc
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got shape {a.shape}: {action!r}")
    if not all(map(math.isfinite, a.tolist() if a.ndim == 1 else a.ravel().tolist())):
        raise ValueError(f"action must be finite, got {a.tolist()}")
    return a


def validate_max_steps(max_steps: int | None) -> int | None:
    """The ``max_steps`` argument of an env (its own step limit) as an int, or None for
    no limit; raise ValueError naming the bad value."""
    if max_steps is None:
        return None
    if isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1:
        raise ValueError(f"max_steps must be an integer >= 1 or None, got {max_steps!r}")
    return int(max_steps)
