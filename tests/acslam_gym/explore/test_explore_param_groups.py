"""ExploreParams in groups: construction from groups or names, replace, validation."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from acslam_gym.explore import (
    PARAM_GROUP,
    ExploreParams,
    FieldParams,
    FrontierParams,
    PlannerParams,
    RobotParams,
    StallParams,
    explore_params_for,
)
from acslam_gym.explore.params import HEADING_DEADBAND


def test_groups_hold_every_parameter_once():
    p = ExploreParams()
    assert [f.name for f in dataclasses.fields(p)] == [
        "field", "frontiers", "planner", "robot", "stall"]
    assert isinstance(p.field, FieldParams) and isinstance(p.frontiers, FrontierParams)
    assert isinstance(p.planner, PlannerParams) and isinstance(p.robot, RobotParams)
    assert isinstance(p.stall, StallParams)
    assert len(PARAM_GROUP) == len(p.flat()) >= 50
    for name, group in PARAM_GROUP.items():  # each reads by name and through its group
        assert getattr(p, name) == getattr(getattr(p, group), name)


def test_names_and_groups_build_the_same_params():
    by_name = ExploreParams(replan_steps=10, v_max=0.4, alpha=2.0)
    by_group = ExploreParams(planner=PlannerParams(replan_steps=10),
                             robot=RobotParams(v_max=0.4), field=FieldParams(alpha=2.0))
    assert by_name == by_group and by_name.planner.replan_steps == 10
    # names override the group they belong to
    mixed = ExploreParams(planner=PlannerParams(replan_steps=10, turn_cost=1.0), turn_cost=2.0)
    assert mixed.replan_steps == 10 and mixed.turn_cost == 2.0


def test_replace_takes_names_and_groups():
    p = ExploreParams()
    q = dataclasses.replace(p, turn_cost=3.0, dt=0.05)
    assert q.turn_cost == 3.0 and q.planner.turn_cost == 3.0 and q.stall_steps == 120
    assert p.turn_cost == 0.0  # the original is unchanged
    r = dataclasses.replace(p, stall=StallParams(stall_time=3.0))
    assert r.stall_steps == 30 and r.planner == p.planner
    assert pickle.loads(pickle.dumps(q)) == q and hash(q) == hash(dataclasses.replace(q))


def test_errors_name_the_bad_parameter():
    with pytest.raises(ValueError, match=r"ExploreParams\.replan_steps must be an integer"):
        ExploreParams(replan_steps=0)
    with pytest.raises(ValueError, match=r"ExploreParams\.replan_steps"):
        PlannerParams(replan_steps=2.5)
    with pytest.raises(ValueError, match=r"ExploreParams\.path_repulsion must be 'full' or "):
        ExploreParams(path_repulsion="none")
    with pytest.raises(ValueError, match=r"ExploreParams\.use_planner must be True or False"):
        ExploreParams(use_planner="yes")
    with pytest.raises(ValueError, match=r"ExploreParams\.v_max must be > 0"):
        RobotParams(v_max=0.0)
    with pytest.raises(ValueError, match=r"ExploreParams\.planner must be a PlannerParams"):
        ExploreParams(planner=RobotParams())
    with pytest.raises(TypeError, match="'replan_step'"):
        ExploreParams(replan_step=10)
    with pytest.raises(ValueError, match="needs use_planner"):
        ExploreParams(frontier_source="grid")


def test_the_factory_sets_values_in_their_groups():
    p = explore_params_for(max_range=20.0, fov=3.14159, v_max=0.4, omega_max=1.2, dt=0.1,
                           robot_radius=0.2)
    # a long-range laser: no heading deadband (the short-range factory has one)
    assert p.robot == RobotParams(robot_radius=0.2, v_max=0.4, omega_max=1.2)
    short = explore_params_for(max_range=1.1, fov=3.14159, v_max=0.4, omega_max=1.2, dt=0.1,
                               robot_radius=0.2)
    assert short.heading_deadband == HEADING_DEADBAND > 0
    assert p.planner.use_planner and p.frontiers.frontier_source == "grid"
    q = explore_params_for(max_range=20.0, fov=3.14159, v_max=0.3, omega_max=1.2, dt=0.1,
                           robot_radius=0.2, params=p)
    assert q.v_max == 0.3 and q.planner == p.planner
