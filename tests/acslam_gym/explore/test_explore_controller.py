"""ExplorerCore end to end: a point robot with pure numpy kinematics and a tiny ray caster.

The world here is walls (segments) and circular landmarks; the scan is cast from the true
pose, and the explorer is given the true pose and landmark positions as its "estimate"
(the SLAM filters are tested elsewhere).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from explore_sim import box, cast
from explore_sim import simulate as _simulate

from acslam_gym.explore import (
    EVENT_DONE,
    EVENT_GAVE_UP,
    ExploreParams,
    ExplorerCore,
    covered_mask,
    default_scan_angles,
)
from acslam_gym.explore.controller import wall_points

R = 1.10
P = ExploreParams.paper(max_range=R)
ANGLES = default_scan_angles(181)


# ---------------------------------------------------------------------- tiny simulator
def simulate(core, pose, walls, circles=None, steps=3000, dt=0.1, record=None):
    """The shared unicycle simulation with this module's scanner."""
    return _simulate(core, pose, walls, ANGLES, R, circles, steps=steps, dt=dt, record=record)


def test_ray_caster_sanity():
    walls = box(0, 0, 2, 2)
    r = cast(np.array([1.0, 1.0, 0.0]), np.array([0.0, math.pi / 2, math.pi / 4]), 5.0, walls)
    np.testing.assert_allclose(r, [1.0, 1.0, math.sqrt(2)])
    r = cast(
        np.array([0.0, 0.0, 0.0]),
        np.array([0.0]),
        5.0,
        box(-9, -9, 9, 9),
        np.array([[1.0, 0.0, 0.25]]),
    )
    np.testing.assert_allclose(r, [0.75])


# ---------------------------------------------------------------------- exploring a room
@pytest.mark.parametrize("seed", range(5))
def test_explores_empty_square_room_until_no_frontier_left(seed):
    size = 3.0
    walls = box(0, 0, size, size)
    rng = np.random.default_rng(seed)
    start = np.array([*rng.uniform(0.7, size - 0.7, 2), rng.uniform(-math.pi, math.pi)])
    core = ExplorerCore(P)
    record: list = []
    k, _, cmd = simulate(core, start, walls, steps=3000, dt=P.dt, record=record)
    assert cmd.done, f"not done after {k} steps"
    assert k < 1500  # 150 s of simulated time for a 3 m room
    assert len(cmd.state.frontiers) == 0 and cmd.state.goal is None
    assert cmd.v == 0.0 and cmd.omega == 0.0
    poses = np.array([rec[1] for rec in record])
    # the robot (radius 0.25 m) never touched a wall
    clearance = np.min(np.minimum(poses[:, :2], size - poses[:, :2]))
    assert clearance > P.robot_radius
    # and has seen (almost) the whole room
    g = np.arange(0.025, size, 0.05)
    cells = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    seen = np.zeros(len(cells), bool)
    for _, pose, ranges, _ in record[::5]:
        seen |= covered_mask(cells, pose, ranges, ANGLES, R, 0.0)
    assert seen.mean() > 0.95
    # commands stayed within the limits
    cmds = np.array([[rec[3].v, rec[3].omega] for rec in record])
    assert np.all((cmds[:, 0] >= 0) & (cmds[:, 0] <= P.v_max))
    assert np.all(np.abs(cmds[:, 1]) <= P.omega_max)


def test_explores_room_with_landmarks_without_touching_them():
    size = 3.0
    walls = box(0, 0, size, size)
    lms = np.array([[1.0, 1.0, 0.06], [2.0, 1.0, 0.06], [2.0, 2.0, 0.06], [1.0, 2.0, 0.06]])
    core = ExplorerCore(P)
    record: list = []
    _, _, cmd = simulate(core, [0.5, 0.5, 0.0], walls, lms, steps=4000, dt=P.dt, record=record)
    assert cmd.done
    poses = np.array([rec[1] for rec in record])
    gap = np.hypot(*(poses[:, None, :2] - lms[None, :, :2]).transpose(2, 0, 1)) - lms[:, 2]
    assert gap.min() > P.robot_radius


# ---------------------------------------------------------------------- local minimum
def test_local_minimum_gives_the_frontier_up_within_the_bound():
    """Goal straight behind a landmark, everything symmetric about the x axis: the
    attraction and the repulsion cancel in front of the landmark."""
    walls = box(-0.6, -0.6, 2.0, 0.6)  # the scan itself offers no frontier
    landmark = np.array([[0.8, 0.0, 0.06]])
    goal = np.array([1.5, 0.0])
    core = ExplorerCore(P)
    assert core.frontier_map.add(goal) == 1
    record: list = []
    k, pose, cmd = simulate(
        core, [0.0, 0.0, 0.0], walls, landmark, steps=2000, dt=P.dt, record=record
    )
    events = [(rec[0], rec[3].state.events) for rec in record if rec[3].state.events]
    give_up = [i for i, e in events if EVENT_GAVE_UP in e]
    assert len(give_up) == 1, events
    # nothing else to explore in the closed box: giving up ends the exploration
    assert cmd.done and cmd.state.events == (EVENT_GAVE_UP, EVENT_DONE)
    np.testing.assert_allclose(cmd.state.blacklist, [goal])
    # it really was stuck: in front of the landmark, outside its r_O
    d_lm = np.hypot(*(pose[:2] - landmark[0, :2]))
    assert landmark[0, 0] - pose[0] > P.r_O and d_lm > P.r_O
    # the documented bound: given up at most stall_steps after the last step that was
    # stall_progress closer than the reference, and within (d0/progress + 1) * stall_steps
    dists = [float(np.hypot(*(goal - rec[1][:2]))) for rec in record]
    ref, last_progress = math.inf, 0
    for i, d in enumerate(dists):
        if d < ref - P.stall_progress:
            ref, last_progress = d, i
    assert give_up[0] - last_progress <= P.stall_steps
    assert give_up[0] <= (math.floor(dists[0] / P.stall_progress) + 1) * P.stall_steps
    assert cmd.state.n_given_up == 1


def test_goal_inside_an_obstacle_is_given_up_too():
    walls = box(-0.6, -0.6, 2.0, 0.6)
    landmark = np.array([[1.2, 0.0, 0.06]])
    goal = np.array([1.25, 0.02])  # within r_O of the landmark: unreachable
    core = ExplorerCore(P)
    core.frontier_map.add(goal)
    record: list = []
    _, _, cmd = simulate(core, [0.0, 0.0, 0.0], walls, landmark, steps=3000, record=record)
    first = next(rec[0] for rec in record if EVENT_GAVE_UP in rec[3].state.events)
    assert first <= (math.floor(np.hypot(*goal) / P.stall_progress) + 1) * P.stall_steps
    np.testing.assert_allclose(cmd.state.blacklist[0], goal)
    # turning on the spot showed a few more frontiers along the box; all handled
    assert cmd.done


# ---------------------------------------------------------------------- enclosed start
def _steps_until_done(core, pose, ranges, limit=200):
    """Steps with the same pose and scan until the core is done; their commands."""
    cmds = []
    while not cmds or not cmds[-1].done:
        assert len(cmds) < limit, "not done"
        cmds.append(core.step(pose, np.zeros((0, 2)), ranges, ANGLES, R))
    return cmds


def test_enclosed_start_turns_round_once_then_is_done_cleanly():
    walls = box(-0.35, -0.35, 0.35, 0.35)  # every beam hits within 0.5 m
    core = ExplorerCore(P)
    ranges = cast(np.zeros(3), ANGLES, R, walls)
    assert ranges.max() < R - 0.5
    cmds = _steps_until_done(core, [0.0, 0.0, 0.0], ranges)
    # nothing found ahead: a turn on the spot (bounded: the estimate here does not turn)
    # before giving up, since the 180-degree scan has not seen behind the robot
    turning = cmds[:-1]
    turn_steps = math.ceil(math.pi / (P.omega_max * P.dt))
    assert turn_steps <= len(turning) <= 2 * turn_steps + 2
    assert all(c.v == 0.0 and c.omega > 0.0 and not c.done for c in turning)
    v, omega, done = cmds[-1]
    assert done is True and v == 0.0 and omega == 0.0
    assert cmds[-1].state.events == (EVENT_DONE,) and cmds[-1].state.goal is None
    assert cmds[-1].state.frontiers.shape == (0, 2)
    assert np.all(np.isfinite(cmds[-1].state.field))
    # latched: later steps stay done with a zero command (and the turn ran only once)
    cmd2 = core.step([0.0, 0.0, 0.5], np.zeros((0, 2)), ranges, ANGLES, R)
    assert cmd2.done and cmd2.v == 0.0 and cmd2.omega == 0.0
    core.reset()
    assert not core.done and core.state is None


# ---------------------------------------------------------------------- API details
def test_step_uses_the_estimated_pose():
    core = ExplorerCore(P)
    free = np.full(181, R)
    cmd = core.step([10.0, -3.0, math.pi / 2], None, free, ANGLES, R)
    f = cmd.state.frontiers
    assert f.shape == (5, 2)
    np.testing.assert_allclose(np.hypot(*(f - [10.0, -3.0]).T), R)
    # goal = straight ahead (the nearest, ties broken by bearing)
    np.testing.assert_allclose(cmd.state.goal, [10.0, -3.0 + R], atol=1e-12)
    assert cmd.v > 0 and cmd.omega == pytest.approx(0.0, abs=1e-9)


def test_landmark_mask_and_state_fields():
    core = ExplorerCore(P)
    free = np.full(181, R)
    lms = np.array([[0.5, 0.1], [np.nan, np.nan]])
    cmd = core.step([0.0, 0.0, 0.0], lms, free, ANGLES, R, landmarks_mask=[True, False])
    s = cmd.state
    np.testing.assert_allclose(s.obstacles, [[0.5, 0.1]])
    np.testing.assert_allclose(s.field, s.attractive + s.repulsive + s.wall_repulsive)
    assert np.linalg.norm(s.repulsive) > 0
    np.testing.assert_allclose(cmd.as_array(), [cmd.v, cmd.omega])
    X, Y, U, V = core.field_grid([0.0, 0.0], 1.0, 7)
    assert U.shape == (7, 7) and np.all(np.isfinite(U)) and np.all(np.isfinite(V))


def test_wall_points_drop_hits_on_landmarks():
    hits = np.array([[0.94, 0.0], [2.0, 2.0]])
    out = wall_points(hits, np.array([[1.0, 0.0]]), None, P)
    np.testing.assert_allclose(out, [[2.0, 2.0]])


@pytest.mark.parametrize(
    "pose, lms, kwargs, match",
    [
        ([np.nan, 0.0, 0.0], None, {}, "pose"),
        ([0.0, 0.0], None, {}, "pose"),
        ([0.0, 0.0, 0.0], np.zeros((3, 3)), {}, "est_landmarks"),
        ([0.0, 0.0, 0.0], [[np.nan, 1.0]], {}, "est_landmarks"),
        ([0.0, 0.0, 0.0], [[1.0, 1.0]], {"landmarks_mask": [True, True]}, "mask"),
        ([0.0, 0.0, 0.0], [[1.0, 1.0]], {"landmark_radii": [0.1, 0.1]}, "landmark_radii"),
    ],
)
def test_step_rejects_bad_inputs(pose, lms, kwargs, match):
    core = ExplorerCore(P)
    with pytest.raises(ValueError, match=match):
        core.step(pose, lms, np.full(181, R), ANGLES, R, **kwargs)


def test_step_rejects_bad_scan():
    core = ExplorerCore(P)
    with pytest.raises(ValueError, match="angles"):
        core.step([0.0, 0.0, 0.0], None, np.full(181, R), ANGLES[:10], R)


# ---------------------------------------------------------------------- grid finish
def _walled_scan():
    """A robot at the origin facing +x whose every beam hits a wall (x = 0.6, y = 1.0,
    y = -0.3): no beam reaches maximum range, so the paper's beams make no frontier; the
    unknown space behind the robot borders the known half-disc."""
    pose = np.array([0.0, 0.0, 0.0])
    walls = box(-3.0, -0.3, 0.6, 1.0)
    return pose, cast(pose, ANGLES, R, walls)


def test_grid_finish_takes_the_grid_boundary_when_the_beams_make_no_frontier():
    pose, ranges = _walled_scan()
    core = ExplorerCore(ExploreParams.paper(R, use_planner=True, grid_finish=True))
    reasons = []

    def selector(choice):
        reasons.append(choice.reason)
        return 0

    core.selector = selector
    cmd = core.step(pose, np.zeros((0, 2)), ranges, ANGLES, R)
    assert not cmd.done and reasons == ["finish"]
    goal = core.goal
    # on the boundary behind the robot, in the part 0.35 m clear of the walls it saw
    assert abs(goal[0]) < 0.1 and 0.275 < goal[1] <= 1.0 - 0.35 + 0.05
    # the paper's rule (no grid finish): nothing to explore
    plain = ExplorerCore(ExploreParams.paper(R, use_planner=True))
    assert _steps_until_done(plain, pose, ranges)[-1].done


def test_grid_finish_gives_up_a_pocket_at_the_robot():
    """Boundary frontiers within blacklist_radius of the robot are given up, not chased."""
    pose = np.array([0.0, 0.0, 0.0])
    ranges = cast(pose, ANGLES, R, box(-3.0, -0.45, 0.6, 0.45))  # a narrow dead end
    core = ExplorerCore(ExploreParams.paper(R, use_planner=True, grid_finish=True))
    cmd = _steps_until_done(core, pose, ranges)[-1]  # after the turn on the spot
    assert cmd.done and cmd.state.events == (EVENT_DONE,)
    assert core.frontier_map.blacklist.shape[0] >= 1


def test_grid_finish_needs_the_planner():
    with pytest.raises(ValueError, match="grid_finish"):
        ExploreParams(grid_finish=True)
