"""ExploreParams: defaults, the paper preset, derived values and validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from acslam_gym.explore import PAPER_FRONTIER_ANGLES, ExploreParams


def test_defaults_are_the_paper_preset_for_110_cm():
    assert ExploreParams() == ExploreParams.paper()
    assert ExploreParams.paper(max_range=1.10) == ExploreParams()


def test_paper_preset_scales_range_dependent_values_only():
    small = ExploreParams.paper(max_range=1.10)
    big = ExploreParams.paper(max_range=20.0)
    assert big.step_length == pytest.approx(10.0)
    assert small.step_length == pytest.approx(0.55)
    assert big.merge_distance / small.merge_distance == pytest.approx(20.0 / 1.10)
    assert big.blacklist_radius / small.blacklist_radius == pytest.approx(20.0 / 1.10)
    # robot-sized quantities do not scale with the laser
    assert big.r_G == small.r_G and big.r_O == small.r_O and big.v_max == small.v_max


def test_paper_preset_accepts_overrides():
    p = ExploreParams.paper(max_range=2.0, step_length=1.0, alpha=2.0)
    assert p.step_length == 1.0 and p.alpha == 2.0
    assert p.merge_distance == pytest.approx(0.3)


def test_derived_values():
    p = ExploreParams()
    assert p.r_O == pytest.approx(p.landmark_radius + p.robot_radius + p.obstacle_margin)
    assert p.r_O == pytest.approx(0.36)
    assert p.r_W == pytest.approx(p.robot_radius + p.wall_margin)
    assert p.reach_radius == pytest.approx(p.r_G + p.goal_tolerance)
    assert p.stall_steps == 60
    assert dataclasses.replace(p, dt=0.05).stall_steps == 120
    # r_O follows the components under dataclasses.replace
    assert dataclasses.replace(p, robot_radius=0.1).r_O == pytest.approx(0.21)


def test_frontier_angles_are_the_papers_five():
    np.testing.assert_allclose(np.rad2deg(PAPER_FRONTIER_ANGLES), [-90, -45, 0, 45, 90])
    assert ExploreParams().frontier_angles == PAPER_FRONTIER_ANGLES


def test_defaults_are_consistent():
    p = ExploreParams()
    # far from the goal the attraction asks for exactly full speed
    assert p.alpha * p.s_G == pytest.approx(p.v_max)
    # the repulsion ramp's maximum beats the attraction's maximum, the cap beats both
    assert p.beta * p.s_O > p.alpha * p.s_G
    assert p.repulsion_cap > p.beta * p.s_O
    assert p.reach_radius > p.r_G


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        ExploreParams().alpha = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "field, value",
    [
        ("alpha", 0.0),
        ("alpha", -1.0),
        ("beta", math.nan),
        ("s_G", math.inf),
        ("r_G", -0.1),
        ("step_length", 0.0),
        ("v_max", -0.5),
        ("omega_max", 0.0),
        ("dt", 0.0),
        ("coverage_margin", -0.01),
        ("blacklist_radius", math.nan),
    ],
)
def test_bad_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ExploreParams(**{field: value})


def test_cap_must_not_be_weaker_than_the_ramp():
    with pytest.raises(ValueError, match="repulsion_cap"):
        ExploreParams(repulsion_cap=0.1)
    with pytest.raises(ValueError, match="wall_cap"):
        ExploreParams(wall_cap=0.1)


def test_bad_choices_raise():
    with pytest.raises(ValueError, match="repulsion_style"):
        ExploreParams(repulsion_style="magic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="wall_normalisation"):
        ExploreParams(wall_normalisation="max")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="frontier_angles"):
        ExploreParams(frontier_angles=())
    with pytest.raises(ValueError, match="max_range"):
        ExploreParams.paper(max_range=0.0)


def test_update_angle_may_be_infinite():
    assert ExploreParams(update_angle=math.inf).update_angle == math.inf


def test_paper_literal_switches_the_extensions_off():
    p = ExploreParams.paper_literal(max_range=2.0)
    assert not p.use_scan_points and not p.remember_scans
    assert p.frontier_clearance == 0.0 and p.update_angle == math.inf
    assert p.step_length == pytest.approx(1.0)
    assert ExploreParams.paper_literal(remember_scans=True).remember_scans
