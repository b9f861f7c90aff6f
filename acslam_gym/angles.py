"""Angle helpers shared by every layer: wrapping to (-pi, pi] and circular means."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

TWO_PI = 2.0 * np.pi


def wrap_angle(a: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap angles to the half-open interval (-pi, pi].

    Works on scalars and arrays; returns a float for scalar input.
    """
    arr = np.asarray(a, dtype=np.float64)
    out = np.pi - np.mod(np.pi - arr, TWO_PI)
    if out.ndim == 0:
        return float(out)
    return out


def circular_mean(angles: ArrayLike, weights: ArrayLike | None = None) -> float:
    """Weighted circular mean of headings, wrapped to (-pi, pi]."""
    a = np.asarray(angles, dtype=np.float64)
    w = np.ones_like(a) if weights is None else np.asarray(weights, dtype=np.float64)
    s = float(np.sum(w * np.sin(a)))
    c = float(np.sum(w * np.cos(a)))
    if s == 0.0 and c == 0.0:
        return 0.0
    return float(wrap_angle(np.arctan2(s, c)))
