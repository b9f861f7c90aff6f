"""The explorer on floor-plan-like worlds: pillar gaps, long-range laser, grid frontiers,
path-following repulsion."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.agents.explorer import FrontierExplorer, run_episode

import acslam_gym  # noqa: F401
from acslam_gym.explore import ExploreParams, GridPlanner, explore_params_for
from acslam_gym.explore.controller import field_terms


def test_turtlebot3_like_pillar_field_is_explored_without_give_up():
    env = gym.make("ACSLAMExplore-v0", map="turtlebot3_world", noise="none",
                   coverage_threshold=1.0)
    result = run_episode(env, FrontierExplorer.for_env(env), seed=0, max_steps=3000)
    assert result.coverage >= 0.95
    assert result.collisions == 0 and result.n_given_up == 0 and result.done
    env.close()


@pytest.mark.slow
def test_an_office_floor_plan_is_explored_with_the_lms100_range():
    env = gym.make("ACSLAMExplore-v0", map="office:2", noise="none", coverage_threshold=1.0,
                   laser_range=20.0)
    explorer = FrontierExplorer.for_env(env)
    assert explorer.params.frontier_source == "grid"
    result = run_episode(env, explorer, seed=0, max_steps=8000)
    assert result.coverage >= 0.95
    assert result.collisions == 0 and result.n_given_up == 0 and result.done
    env.close()


def test_the_factory_caps_long_range_quantities_and_keeps_the_paper_preset():
    kw = dict(fov=np.pi, v_max=0.4, omega_max=1.5, dt=0.1, robot_radius=0.25)
    short = explore_params_for(max_range=1.10, **kw)
    paper = ExploreParams.paper(1.10)
    assert (short.step_length, short.merge_distance, short.blacklist_radius) == (
        paper.step_length, paper.merge_distance, paper.blacklist_radius)
    assert short.frontier_source == "beams"
    far = explore_params_for(max_range=20.0, **kw)
    assert far.step_length == 1.0 and far.merge_distance == 0.5 and far.blacklist_radius == 0.5
    assert far.frontier_source == "grid"
    with pytest.raises(ValueError, match="needs use_planner"):
        ExploreParams(frontier_source="grid")
    with pytest.raises(ValueError, match="path_repulsion"):
        ExploreParams(path_repulsion="none")


def test_grid_boundary_frontiers_mark_the_open_side_of_a_known_room():
    prm = ExploreParams.paper(1.10, use_planner=True)
    planner = GridPlanner(prm)
    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    ranges = np.full(181, 1.10)
    ranges[:60] = 0.5  # a wall close on the right
    planner.add_scan(np.array([0.0, 0.0, 0.0]), ranges, angles, 1.10)
    pts = planner.boundary_frontiers(0.5, 0.35)
    assert pts.shape[0] >= 1
    d = np.hypot(pts[:, 0], pts[:, 1])
    assert np.all(d > 0.8), "frontiers lie at the edge of the seen disc, not inside"
    assert np.all(pts[:, 0] > -0.2), "nothing behind the robot was seen"
    assert GridPlanner(prm).boundary_frontiers(0.5, 0.35).shape == (0, 2)


def test_lateral_path_repulsion_keeps_the_sideways_push_and_drops_the_brake():
    prm = dataclasses.replace(ExploreParams(), path_repulsion="lateral")
    full = dataclasses.replace(prm, path_repulsion="full")
    pose = np.array([0.0, 0.0, 0.0])
    goal, waypoint = np.array([2.0, 0.0]), np.array([0.4, 0.0])
    hits = np.array([[0.3, 0.3]])  # ahead and to the left, within the ramp
    f_lat, att, _rep, wall = field_terms(pose, goal, waypoint, 2.0, np.zeros((0, 2)), None,
                                         hits, prm)
    f_full = field_terms(pose, goal, waypoint, 2.0, np.zeros((0, 2)), None, hits, full)[0]
    assert wall[0] < 0 and wall[1] < 0  # pushes back and to the right
    np.testing.assert_allclose(f_full, att + wall)
    assert f_lat[0] == pytest.approx(att[0])  # no braking along the path
    assert f_lat[1] == pytest.approx(wall[1])  # the sideways push stays
    # without a path (straight attraction) the paper's sum is used
    np.testing.assert_allclose(
        field_terms(pose, goal, None, 2.0, np.zeros((0, 2)), None, hits, prm)[0],
        field_terms(pose, goal, None, 2.0, np.zeros((0, 2)), None, hits, full)[0])


def test_laser_range_option_sets_the_lidar_range():
    env = gym.make("ACSLAMSensors-v0", map="small_room", laser_range=20.0)
    assert env.unwrapped.world_config.lidar.max_range == 20.0
    assert env.unwrapped.max_range == 20.0
    with pytest.raises(ValueError, match="laser_range"):
        gym.make("ACSLAMSensors-v0", map="small_room", laser_range=-1.0)
    env.close()


def test_path_repulsion_gain_zero_lets_only_the_capped_disc_push_on_a_path():
    prm = dataclasses.replace(ExploreParams(), path_repulsion="lateral",
                              path_repulsion_gain=0.0)
    pose = np.array([0.0, 0.0, 0.0])
    goal, waypoint = np.array([2.0, 0.0]), np.array([0.4, 0.0])
    ramp_hit = np.array([[0.3, 0.3]])  # within the ramp: no push on the path
    f, att, _rep, wall = field_terms(pose, goal, waypoint, 2.0, np.zeros((0, 2)), None,
                                     ramp_hit, prm)
    assert np.hypot(*wall) > 0
    np.testing.assert_allclose(f, att)
    disc_hit = np.array([[0.1, 0.15]])  # inside r_W: the capped push stays in full
    f, att, _rep, wall = field_terms(pose, goal, waypoint, 2.0, np.zeros((0, 2)), None,
                                     disc_hit, prm)
    np.testing.assert_allclose(f, att + wall)
    # half the gain, half the sideways push
    half = dataclasses.replace(prm, path_repulsion_gain=0.5)
    one = dataclasses.replace(prm, path_repulsion_gain=1.0)
    f_half = field_terms(pose, goal, waypoint, 2.0, np.zeros((0, 2)), None, ramp_hit, half)[0]
    f_one = field_terms(pose, goal, waypoint, 2.0, np.zeros((0, 2)), None, ramp_hit, one)[0]
    assert f_half[1] == pytest.approx(0.5 * f_one[1])
    with pytest.raises(ValueError, match="path_repulsion_gain"):
        ExploreParams(path_repulsion_gain=-0.1)
    with pytest.raises(ValueError, match="path_smoothing_margin"):
        ExploreParams(path_smoothing_margin=float("nan"))


def test_the_factory_follows_smoothed_paths_without_the_ramps():
    prm = explore_params_for(max_range=1.10, fov=np.pi, v_max=0.5, omega_max=1.5, dt=0.1,
                             robot_radius=0.25)
    assert prm.path_smoothing and prm.path_repulsion == "lateral"
    assert prm.path_repulsion_gain == 0.0 and prm.turn_cost == 3.0
