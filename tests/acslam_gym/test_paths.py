"""Path smoothness: heading change per metre of a trajectory."""

import math

import numpy as np
import pytest

from acslam_gym.paths import path_smoothness


def test_straight_line_has_no_heading_change():
    x = np.linspace(0, 2, 21)
    s = path_smoothness(np.column_stack([x, np.zeros_like(x), np.zeros_like(x)]))
    assert s.heading_change_rad == 0.0 and s.length_m == pytest.approx(2.0)
    assert s.heading_change_per_m == 0.0


def test_a_wiggle_counts_both_turns_and_wraps_at_pi():
    th = np.array([0.0, 0.2, -0.2, 0.0, math.pi - 0.1, -math.pi + 0.1])
    x = np.arange(th.size) * 0.5
    s = path_smoothness(np.column_stack([x, np.zeros_like(x), th]))
    assert s.heading_change_rad == pytest.approx(0.2 + 0.4 + 0.2 + (math.pi - 0.1) + 0.2)
    assert s.heading_change_per_m == pytest.approx(s.heading_change_rad / 2.5)


def test_turning_on_the_spot_has_no_length_and_bad_input_raises():
    s = path_smoothness([[0, 0, 0], [0, 0, 1.0]])
    assert s.length_m == 0 and math.isnan(s.heading_change_per_m)
    assert path_smoothness(np.zeros((1, 3))).heading_change_rad == 0.0
    with pytest.raises(ValueError, match="shape"):
        path_smoothness(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="finite"):
        path_smoothness([[0, 0, np.nan], [1, 0, 0]])
