"""Parameters of the frontier explorer (Section 4) and the potential field (Section 5).

The paper gives the form of Eq. 17-22 but no numbers for alpha, beta, r_G, s_G, r_O or
s_O, and only "about one metre" (real robot, 20 m laser) for the step between frontier
updates. The defaults below are chosen for the project's paper preset
(docs/paper-reading.md#units-and-scale: 5 m x 5 m room, 180-degree LRF with 1.10 m range,
Pioneer 3-DX of radius 0.25 m, landmark posts of radius 0.06 m) and are documented one by one in
the groups of :class:`ExploreParams`: :class:`FieldParams`, :class:`FrontierParams`,
:class:`PlannerParams`, :class:`RobotParams` and :class:`StallParams`.

Units are SI throughout. The field of Eq. 17-22 is read as a velocity (Eq. 22 turns its
length into the speed ``v``), so ``alpha`` and ``beta`` are gains in 1/s and the field
components are in m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

RepulsionStyle = Literal["radial", "paper"]
PointNormalisation = Literal["capped", "strongest", "mean", "sum"]
PathRepulsion = Literal["full", "lateral"]
FrontierSource = Literal["beams", "grid"]

#: The paper's five frontier directions: 0, 45, 90, 135 and 180 degrees of the scan, i.e.
#: -90, -45, 0, +45, +90 degrees in the robot frame (0 ahead, positive to the left).
PAPER_FRONTIER_ANGLES: tuple[float, ...] = tuple(
    float(a) for a in np.deg2rad([-90.0, -45.0, 0.0, 45.0, 90.0])
)

#: Range-dependent quantities are given as fractions of the LRF range by :meth:`paper`.
STEP_FRACTION = 0.5
MERGE_FRACTION = 0.15
BLACKLIST_FRACTION = 0.25


@dataclass(frozen=True)
class FieldParams:
    """The potential field (Section 5, Eq. 17-21): attraction, repulsion of the
    landmarks and of the scan's hit points, and how they combine on a planned path.

    ``robot_radius`` is in :class:`RobotParams`; ``r_O`` and ``r_W`` need it and are
    properties of :class:`ExploreParams`.

    Attributes:
        alpha: gain (1/s). Default 1.0, so that ``alpha * s_G`` = 0.5 m/s = ``v_max``: far
            from the goal the robot drives at full speed, inside ``s_G + r_G`` it slows
            down linearly.
        r_G: goal radius (m). Default 0.15 m. Eq. 17 is 0 inside it.
        s_G: width (m) of the ring outside ``r_G`` in which the attraction grows linearly.
            Default 0.5 m.
        goal_tolerance: a frontier counts as reached (and is removed) when the robot is
            within ``reach_radius = r_G + goal_tolerance``. Default 0.03 m. Eq. 17 decays
            continuously to 0 at ``r_G``, so a robot driven by it only approaches the
            ``r_G`` circle asymptotically; the tolerance makes "reached" happen in finite
            time (about ``ln(s_G / goal_tolerance) / alpha`` = 2.8 s from the ramp's edge).
        beta: gain (1/s). Default 3.0: the ramp's maximum ``beta * s_O`` = 0.75 m/s is larger
            than the attraction's maximum 0.5 m/s, so a goal alone cannot pull the robot
            into the "infinite" disc.
        landmark_radius, robot_radius, obstacle_margin: ``r_O`` is read as the distance
            between the robot's centre and a landmark's centre at which they would
            (nearly) touch: ``r_O = landmark_radius + robot_radius + obstacle_margin``.
            Defaults 0.06 m (the presets' posts), 0.25 m (Pioneer 3-DX), 0.05 m, so
            ``r_O`` = 0.36 m. The SLAM estimate has only landmark centres; a per-landmark
            radius can be given to :func:`~acslam_gym.explore.potential_field.repulsive`.
        s_O: width (m) of the ring outside ``r_O`` in which the repulsion decays linearly
            to 0. Default 0.25 m. The third case of Eq. 19-20 is read as
            ``d > s_O + r_O`` (docs/paper-reading.md#potential-field; the paper prints
            ``s_G + r_G``).
        repulsion_cap: magnitude (m/s) that replaces the "infinite" repulsion inside
            ``r_O``. Default 2.0 m/s (4 x ``v_max``): it dominates the goal and a few ramp
            terms, yet every command stays finite. Must be >= ``beta * s_O``.
        repulsion_style: how the capped vector inside ``r_O`` is directed. ``"radial"``
            (default): ``repulsion_cap`` along the unit vector pointing away from the
            obstacle. ``"paper"``: Eq. 19-20 literally, ``(-sign(cos th), -sign(sin th)) *
            repulsion_cap`` (a diagonal vector of length up to ``sqrt(2) * cap``).
        landmark_merge_distance: extension: estimated landmarks closer than this (m) to
            one another are one obstacle; of each such group only the landmark nearest to
            the robot repels (greedy, nearest first). Default 0.2 m. A SLAM map can hold
            several copies of one post (a failed data association); Eq. 19-22 sums the
            copies, and a post copied k times repels k times as hard, which traps the robot
            between the posts of a dense map. Two real posts this close leave no gap for
            the robot anyway (``2 * robot_radius`` = 0.5 m), so merging them loses no
            passage; keeping the nearest copy keeps the strongest push. 0 disables it.
        use_scan_points: add the hit-point term to Eq. 21-22. Default True. Set False for
            the paper's field exactly.
        wall_margin: ``r_W = robot_radius + wall_margin`` (a hit point has no size).
            Default 0.05 m, so ``r_W`` = 0.30 m.
        s_W, beta_W, wall_cap: ring width (m), gain (1/s) and cap (m/s) of Eq. 19-20
            applied to each hit point. Defaults 0.25 m, 3.0 /s, 2.0 m/s.
        wall_normalisation: how the per-point terms are combined so that a wall seen by
            many beams does not overpower the goal. ``"strongest"`` (default): the sum's
            direction with the magnitude of the strongest single term (a wall pushes like
            its nearest point, a corner pushes along the bisector). ``"mean"``: the sum
            divided by the number of points within ``s_W + r_W``. ``"sum"``: the plain sum.
        path_repulsion: how the repulsion (Eq. 19-20 and the hit points) combines with
            the attraction while a planned path is followed. ``"full"`` (default here, the
            paper's sum Eq. 21): all of it; between two posts or a post and a wall whose
            ramps overlap the pushes can cancel the pull along the path, and the robot
            stops in a gap it fits through (a local minimum the planner has already
            solved). ``"lateral"``: the part of the repulsion that points against the
            path direction is dropped, the sideways part is kept, so obstacles steer the
            robot but cannot stop it on a path that already keeps ``robot_radius +
            planner_margin`` of clearance; without a path the paper's sum is used.
            :func:`explore_params_for` switches it on.
        path_repulsion_gain: with ``path_repulsion="lateral"``, the factor on the
            sideways part of the ramps' push (Eq. 19-20 and the hit points outside their
            capped discs). Default 1.0. :func:`explore_params_for` uses 0: on a planned
            path, which already keeps ``robot_radius + planner_margin`` of clearance, the
            ramps no longer steer (their pushes, passing post after post, made the robot
            weave along corridors and post rows); inside an obstacle's capped disc the
            full push of Eq. 19-20 stays, and without a path the paper's sum is used.
    """

    alpha: float = 1.0
    r_G: float = 0.15
    s_G: float = 0.5
    goal_tolerance: float = 0.03
    beta: float = 3.0
    landmark_radius: float = 0.06
    obstacle_margin: float = 0.05
    s_O: float = 0.25
    repulsion_cap: float = 2.0
    repulsion_style: RepulsionStyle = "radial"
    landmark_merge_distance: float = 0.2
    use_scan_points: bool = True
    wall_margin: float = 0.05
    s_W: float = 0.25
    beta_W: float = 3.0
    wall_cap: float = 2.0
    wall_normalisation: PointNormalisation = "strongest"
    path_repulsion: PathRepulsion = "full"
    path_repulsion_gain: float = 1.0

    def __post_init__(self) -> None:
        _check_group(self, 'field')
        if self.repulsion_cap < self.beta * self.s_O:
            raise ValueError(
                f"ExploreParams.repulsion_cap ({self.repulsion_cap!r}) must be >= beta * s_O "
                f"({self.beta * self.s_O!r}): the capped 'infinite' repulsion of Eq. 19-20 "
                "may not be weaker than the ramp next to it"
            )
        if self.wall_cap < self.beta_W * self.s_W:
            raise ValueError(
                f"ExploreParams.wall_cap ({self.wall_cap!r}) must be >= beta_W * s_W "
                f"({self.beta_W * self.s_W!r})"
            )


@dataclass(frozen=True)
class FrontierParams:
    """Frontier detection and bookkeeping (Section 4).

    Attributes:
        step_length: distance (m) the estimated pose must move from the pose of the last
            frontier update before the next update (Section 4.2: "moves a meter forward"
            on the real robot with a 20 m laser). Default 0.55 m = 0.5 x 1.10 m: each new
            half-disc overlaps the previous one by half. :meth:`paper` scales it with the
            LRF range.
        initial_turn: extension: before exploring, turn on the spot counter-clockwise by
            this angle (rad) at ``omega_max`` (:class:`.ExplorerCore`, step 0). Default 0
            (off, the paper). ``2 pi - fov`` looks all round; :class:`acslam_gym.agents.explorer.
            FrontierExplorer` uses that (pi for the 180-degree LRF).
        update_angle: extension: an update also happens when the heading has turned by more
            than this (rad) since the last update, so that turning on the spot deletes the
            frontiers the scan now covers. Default pi/2. ``math.inf`` disables it (the
            paper's rule exactly).
        merge_distance: a new frontier within this distance (m) of a kept one (or of an
            earlier one of the same update) is a duplicate and dropped; the kept one stays
            with its age. Default 0.165 m = 0.15 x range.
        blacklist_radius: :meth:`FrontierMap.give_up` blacklists a point; no frontier is
            created within this distance (m) of a blacklisted point again, and kept ones
            inside it are removed with it. Default 0.275 m = 0.25 x range.
        frontier_angles: robot-frame directions (rad) of the frontier beams. Default the
            paper's -90, -45, 0, 45, 90 degrees.
        frontier_angle_tol: the beam nearest a frontier direction is used only if it lies
            within this angle (rad) of it. Default 5 degrees.
        max_range_tol: a beam "reaches maximum range" when ``range >= max_range -
            max_range_tol``; shorter beams are hits. Default 0.01 m (3 sigma of the
            preset's 1e-5 m^2 range noise).
        coverage_margin: Fig. 7: a kept frontier is covered (deleted) by the current scan
            when its bearing is inside the field of view and its distance is below the
            range measured at that bearing minus this margin (m). Default 0.05 m.
        remember_scans: extension: keep the scans of past frontier updates and do not
            create a frontier inside the area one of them covered (same test and margin as
            Fig. 7). Default True. The paper only tests the current scan; without the
            memory, frontiers are recreated in explored space and exploring a closed room
            never ends. False gives the paper's rule exactly.
        frontier_clearance: extension: a new frontier within this distance (m) of a hit
            point of the same scan is not created. Default 0.1 m. A frontier next to a wall
            or post (including one just behind a wall at ``max_range - max_range_tol``) can
            neither be covered later (Fig. 7 needs ``coverage_margin`` of free beam beyond
            it) nor reached, and would only be given up after a stall. In simulation
            (paper preset maps) 0.1 m halves the give-ups and the exploration time at equal
            coverage; 0.15 m and more starve dense maps of frontiers. 0 disables it.
        frontier_source: ``"beams"`` (default, Section 4.1: frontiers where the paper's
            frontier beams reach maximum range) or ``"grid"`` (extension, needs
            ``use_planner``: after every frontier update the frontiers are the groups of
            known free cells of the planner's grid next to unknown ones, at least
            ``frontier_clearance`` from wall hits, :meth:`.GridPlanner.boundary_frontiers`;
            no wall-bounded pocket is left, and with a long-range laser, whose beams rarely
            reach maximum range indoors, there are frontiers at all).
        grid_frontier_min_size: with ``frontier_source="grid"`` (or ``grid_finish``),
            boundary groups shorter than this (m) are no frontier (gaps a robot cannot see
            through). Default 0.5 m.
        grid_finish: extension (needs ``use_planner``; with ``frontier_source="beams"``):
            when no beam frontier is left, exploration does not end yet: the planner grid's
            boundary frontiers (:meth:`.GridPlanner.boundary_frontiers`, as for
            ``frontier_source="grid"``) become the frontiers, and it ends only when they run
            out too. The paper's five beams make a frontier only where a beam reaches
            maximum range, so a pocket that every frontier beam saw bounded by a wall (a
            strip along a wall behind a post, a corner) is never visited. A grid frontier
            within ``blacklist_radius`` of the robot when the sweep runs (the robot is
            there and its scan has been added) is given up instead. Default False;
            :func:`explore_params_for` switches it on for the short-range laser.
        grid_finish_min_size: with ``grid_finish``, the ``min_size`` (m) of the grid
            boundary groups taken. Default 0 m: every group at least ``robot_radius +
            frontier_clearance`` from the wall hits (a pocket along a wall is narrow where
            the robot can stand).
    """

    step_length: float = STEP_FRACTION * 1.10
    update_angle: float = math.pi / 2.0
    initial_turn: float = 0.0
    merge_distance: float = MERGE_FRACTION * 1.10
    blacklist_radius: float = BLACKLIST_FRACTION * 1.10
    frontier_angles: tuple[float, ...] = PAPER_FRONTIER_ANGLES
    frontier_angle_tol: float = math.radians(5.0)
    max_range_tol: float = 0.01
    coverage_margin: float = 0.05
    remember_scans: bool = True
    frontier_clearance: float = 0.1
    frontier_source: FrontierSource = "beams"
    grid_frontier_min_size: float = 0.5
    grid_finish: bool = False
    grid_finish_min_size: float = 0.0

    def __post_init__(self) -> None:
        _check_group(self, 'frontiers')
        angles = tuple(float(a) for a in self.frontier_angles) if isinstance(
            self.frontier_angles, (tuple, list, np.ndarray)) else ()
        if len(angles) == 0 or not all(math.isfinite(a) for a in angles):
            raise ValueError(
                "ExploreParams.frontier_angles must be a non-empty tuple of finite angles, "
                f"got {self.frontier_angles!r}"
            )
        object.__setattr__(self, "frontier_angles", angles)


@dataclass(frozen=True)
class PlannerParams:
    """Path planning and goal order (extension, :mod:`acslam_gym.explore.planner`;
    the paper uses the field alone, docs/paper-reading.md#potential-field recovers from
    its local minima).

    Attributes:
        use_planner: plan on a grid of the known free space (the update scans) and steer
            the attraction of Eq. 17-18 along the path; the goal is the frontier with the
            cheapest path (frontiers with none fall back to the straight-line nearest and
            the paper's field). Default False here (the paper's explorer);
            :class:`acslam_gym.agents.explorer.FrontierExplorer` switches it on.
        planner_resolution: grid cell size (m). Default 0.05 m (the coverage grid's).
        planner_margin: hard clearance beyond the robot's radius (m): a cell is
            traversable when its distance to a wall hit, or to a landmark's surface, is at
            least ``robot_radius + planner_margin``. Default 0.03 m, so that the robot
            fits between posts 0.9 m apart and between a post and a wall 0.59 m apart.
        planner_soft_clearance: within this distance (m) beyond the hard clearance a cell
            costs more, up to ``1 + planner_clearance_cost``. Defaults 0.25 m and 4.0:
            paths keep to the middle of passages.
        planner_goal_radius: a frontier is reachable when a traversable cell lies within
            this distance (m) of it (frontiers lie just outside the known area). Default
            0.35 m.
        planner_start_radius: cells this close (m) to the robot are traversable with any
            positive clearance (the robot may stand nearer a wall than the hard clearance).
            Default 0.3 m.
        planner_lookahead: distance (m) along the path of the point the attraction aims
            at (pure pursuit). Default 0.4 m.
        replan_steps: the path is re-planned at every frontier update, when the goal
            changes, and at least every this many control steps. Default 20 (2 s). Against 10,
            on Table 2 (10 seeds, all successful either way): 99 % coverage after 548 vs
            575 steps (sparse) and 909 vs 873 (compressed, where one seed stops at 97.9 %
            instead of passing 99 %); the frontier-choice env runs 20 % faster.
        path_smoothing: extension: the planner's 8-connected grid path is shortcut into
            straight segments (:func:`.planner.shortcut_path`, string pulling on the
            traversable cells), which the look-ahead point then follows; no staircase to
            steer along. Default False; :func:`explore_params_for` switches it on.
        path_smoothing_margin: a shortcut keeps a clearance of at least ``robot_radius +
            planner_margin + path_smoothing_margin`` (m), or the smallest clearance of the
            grid-path cells it replaces if that is less. Default 0.05 m.
        turn_cost: goal order (Section 5's "nearest", :class:`.GoalChoice`): a candidate
            costs its path length plus this many metres per radian of bearing away from
            the heading (m/rad). Default 0 (the paper's nearest); :func:`explore_params_for`
            uses 3 m/rad, which keeps the robot going the way it faces instead of
            turning back at every frontier update (on Table 2's maps the heading change
            per metre falls with the turn cost up to about 2-3 m/rad and no further).
        planner_search_radius: extension (m): 0 (default) searches the whole known area
            at every plan; a positive radius ``L`` searches only the cells within path
            cost ``L`` of the robot (on the box of half-width ``L`` around it) and doubles
            ``L`` until the search holds what the plan is asked for: the goal's path
            (``want=[i]``), or the frontier that is first in the goal order
            (:class:`.GoalChoice`: path plus ``turn_cost`` per radian of bearing, which
            must be ``<= L``, so that no frontier left out can come before it); frontiers
            farther than the last ``L`` then report ``inf``. The cost of a plan follows
            the distance to the frontiers instead of the size of the known area.
            :func:`explore_params_for` uses :data:`LONG_RANGE_SEARCH_RADIUS` for a
            long-range laser.
    """

    use_planner: bool = False
    planner_resolution: float = 0.05
    planner_margin: float = 0.03
    planner_soft_clearance: float = 0.25
    planner_clearance_cost: float = 4.0
    planner_goal_radius: float = 0.35
    planner_start_radius: float = 0.3
    planner_lookahead: float = 0.4
    replan_steps: int = 20
    path_smoothing: bool = False
    path_smoothing_margin: float = 0.05
    turn_cost: float = 0.0
    planner_search_radius: float = 0.0

    def __post_init__(self) -> None:
        _check_group(self, 'planner')
        if (
            isinstance(self.replan_steps, bool)
            or not isinstance(self.replan_steps, (int, np.integer))
            or self.replan_steps < 1
        ):
            raise ValueError(
                f"ExploreParams.replan_steps must be an integer >= 1, got {self.replan_steps!r}"
            )


@dataclass(frozen=True)
class RobotParams:
    """The robot: its size and the differential-drive command (Eq. 22 -> (v, omega)).

    Attributes:
        robot_radius: the robot's radius (m), part of ``r_O`` and ``r_W`` (see
            :class:`FieldParams`) and of the planner's clearance. Default 0.25 m
            (Pioneer 3-DX).
        v_max: forward speed limit (m/s). Default 0.5.
        omega_max: turn-rate limit (rad/s). Default 1.5.
        k_omega: heading gain (1/s): ``omega = clip(k_omega * wrap(heading - theta))``.
            Default 2.0.
        heading_deadband: extension (rad): a heading error ``|e|`` up to this drives
            straight on (``omega = 0``); larger errors turn at ``k_omega * e``. The small
            corrections it drops add up to heading change without changing the route.
            Default 0 (the paper: always steer).
    """

    robot_radius: float = 0.25
    v_max: float = 0.5
    omega_max: float = 1.5
    k_omega: float = 2.0
    heading_deadband: float = 0.0

    def __post_init__(self) -> None:
        _check_group(self, 'robot')


@dataclass(frozen=True)
class StallParams:
    """Stall / local-minimum detection.

    Attributes:
        dt: control period (s), only used to turn ``stall_time`` into control steps.
            Default 0.1 s.
        stall_time: when the distance to the goal has not decreased by more than
            ``stall_progress`` during this long, a frontier update is forced and the goal,
            unless that update finds it covered, is given up (blacklisted). Default 6 s
            (room for a half turn on the spot at ``omega_max``, about 2.1 s, and a detour).
        stall_progress: minimum progress (m) that resets the stall timer. Default 0.05 m.
    """

    dt: float = 0.1
    stall_time: float = 6.0
    stall_progress: float = 0.05

    def __post_init__(self) -> None:
        _check_group(self, 'stall')


#: The parameter groups of :class:`ExploreParams`: attribute name -> group class.
GROUPS: dict[str, type] = {
    "field": FieldParams,
    "frontiers": FrontierParams,
    "planner": PlannerParams,
    "robot": RobotParams,
    "stall": StallParams,
}
#: Every parameter's name -> the group that holds it.
PARAM_GROUP: dict[str, str] = {
    f.name: g for g, cls in GROUPS.items() for f in fields(cls)
}

_POSITIVE = frozenset((
    "alpha", "s_G", "beta", "s_O", "repulsion_cap", "s_W", "beta_W", "wall_cap",
    "step_length", "update_angle", "v_max", "omega_max", "k_omega", "dt", "stall_time",
    "stall_progress", "robot_radius", "planner_resolution", "planner_goal_radius",
    "planner_lookahead",
))
_NON_NEGATIVE = frozenset((
    "r_G", "goal_tolerance", "landmark_radius", "obstacle_margin", "landmark_merge_distance",
    "initial_turn", "wall_margin", "merge_distance", "blacklist_radius", "frontier_clearance",
    "frontier_angle_tol", "max_range_tol", "coverage_margin", "planner_margin",
    "planner_soft_clearance", "planner_clearance_cost", "planner_start_radius", "turn_cost",
    "planner_search_radius",
    "grid_frontier_min_size", "grid_finish_min_size", "path_repulsion_gain",
    "path_smoothing_margin",
    "heading_deadband",
))
_CHOICES: dict[str, tuple[object, ...]] = {
    "repulsion_style": ("radial", "paper"),
    "wall_normalisation": ("capped", "strongest", "mean", "sum"),
    "path_repulsion": ("full", "lateral"),
    "frontier_source": ("beams", "grid"),
}
_FLAGS = frozenset((
    "use_scan_points", "remember_scans", "use_planner", "path_smoothing", "grid_finish",
))


def _check_group(group: object, name: str) -> None:
    """Validate one group's numbers, choices and flags; errors name the parameter as
    ``ExploreParams.<parameter>`` (``ExploreParams(<parameter>=...)`` sets it)."""
    for f in fields(group):  # type: ignore[arg-type]
        value = getattr(group, f.name)
        if f.name in _POSITIVE:
            if isinstance(value, bool) or not (
                isinstance(value, (int, float)) and value > 0 and not math.isnan(value)
            ):
                raise ValueError(f"ExploreParams.{f.name} must be > 0, got {value!r}")
            if f.name != "update_angle" and not math.isfinite(value):
                raise ValueError(f"ExploreParams.{f.name} must be finite, got {value!r}")
        elif f.name in _NON_NEGATIVE:
            if isinstance(value, bool) or not (
                isinstance(value, (int, float)) and math.isfinite(value) and value >= 0
            ):
                raise ValueError(
                    f"ExploreParams.{f.name} must be a finite number >= 0, got {value!r}"
                )
        elif f.name in _CHOICES and value not in _CHOICES[f.name]:
            options = " or ".join(repr(c) for c in _CHOICES[f.name])
            raise ValueError(f"ExploreParams.{f.name} must be {options}, got {value!r}")
        elif f.name in _FLAGS and not isinstance(value, (bool, np.bool_)):
            raise ValueError(f"ExploreParams.{f.name} must be True or False, got {value!r}")


@dataclass(frozen=True, init=False)
class ExploreParams:
    """Every knob of the frontier explorer and the potential-field controller, in groups.

    ``field`` (:class:`FieldParams`: Eq. 17-21), ``frontiers`` (:class:`FrontierParams`:
    Section 4), ``planner`` (:class:`PlannerParams`: the grid planner and the goal
    order), ``robot`` (:class:`RobotParams`: size and Eq. 22's command) and ``stall``
    (:class:`StallParams`). Each group's class documents its parameters one by one.

    Build it from groups, from parameter names, or both (names override the groups they
    belong to)::

        ExploreParams(planner=PlannerParams(replan_steps=10))
        ExploreParams(replan_steps=10, v_max=0.4)
        dataclasses.replace(params, turn_cost=0.0)   # names work here too

    Every parameter also reads by its name (``params.replan_steps`` is
    ``params.planner.replan_steps``). A bad value raises ``ValueError`` naming the
    parameter; an unknown name raises ``TypeError`` naming it.
    """

    field: FieldParams
    frontiers: FrontierParams
    planner: PlannerParams
    robot: RobotParams
    stall: StallParams

    def __init__(
        self,
        field: FieldParams | None = None,
        frontiers: FrontierParams | None = None,
        planner: PlannerParams | None = None,
        robot: RobotParams | None = None,
        stall: StallParams | None = None,
        **params: object,
    ) -> None:
        given = {"field": field, "frontiers": frontiers, "planner": planner, "robot": robot,
                 "stall": stall}
        unknown = sorted(set(params) - set(PARAM_GROUP))
        if unknown:
            raise TypeError(
                f"ExploreParams has no parameter {unknown[0]!r} (groups: "
                f"{', '.join(GROUPS)}; parameters: see the group classes)"
            )
        for g, cls in GROUPS.items():
            group = given[g]
            if group is None:
                group = cls()
            elif not isinstance(group, cls):
                raise ValueError(
                    f"ExploreParams.{g} must be a {cls.__name__}, got {type(group).__name__}")
            mine = {k: v for k, v in params.items() if PARAM_GROUP[k] == g}
            if mine:
                group = replace(group, **mine)
            object.__setattr__(self, g, group)
            for f in fields(group):  # every parameter also readable by name
                object.__setattr__(self, f.name, getattr(group, f.name))
        if self.frontiers.frontier_source == "grid" and not self.planner.use_planner:
            raise ValueError("ExploreParams.frontier_source='grid' needs use_planner=True")
        if self.frontiers.grid_finish and not self.planner.use_planner:
            raise ValueError("ExploreParams.grid_finish=True needs use_planner=True")

    if TYPE_CHECKING:  # the parameters read by name (set in __init__)
        def __getattr__(self, name: str) -> Any: ...

    def flat(self) -> dict[str, object]:
        """Every parameter by name (for JSON reports and ``dataclasses.replace``)."""
        return {n: getattr(self, n) for n in PARAM_GROUP}

    # ------------------------------------------------------------------ derived values
    @property
    def r_O(self) -> float:
        """Eq. 19-20 obstacle radius: landmark radius + robot radius + margin (m)."""
        return self.landmark_radius + self.robot_radius + self.obstacle_margin

    @property
    def r_W(self) -> float:
        """Radius of the capped region around a scan hit point: robot radius + margin (m)."""
        return self.robot_radius + self.wall_margin

    @property
    def reach_radius(self) -> float:
        """A frontier within this distance of the robot counts as reached (m)."""
        return self.r_G + self.goal_tolerance

    @property
    def stall_steps(self) -> int:
        """``stall_time`` in control steps: the give-up bound of a stuck robot."""
        return max(1, math.ceil(self.stall_time / self.dt - 1e-9))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def paper(cls, max_range: float = 1.10, **overrides: object) -> ExploreParams:
        """The paper preset for an LRF of range ``max_range`` (m).

        The range-dependent quantities scale with the range: ``step_length = 0.5 R``,
        ``merge_distance = 0.15 R``, ``blacklist_radius = 0.25 R``. Everything else keeps
        the class defaults (robot-sized quantities do not scale with the laser). Keyword
        ``overrides`` replace any field.
        """
        if not (isinstance(max_range, (int, float)) and math.isfinite(max_range) and max_range > 0):
            raise ValueError(f"max_range must be a positive number of metres, got {max_range!r}")
        values: dict[str, object] = {
            "step_length": STEP_FRACTION * float(max_range),
            "merge_distance": MERGE_FRACTION * float(max_range),
            "blacklist_radius": BLACKLIST_FRACTION * float(max_range),
        }
        values.update(overrides)
        return cls(**values)  # type: ignore[arg-type]

    @classmethod
    def paper_literal(cls, max_range: float = 1.10, **overrides: object) -> ExploreParams:
        """:meth:`paper` with every extension switched off, for ablations.

        No hit-point repulsion, no merging of close landmarks, no known-area memory, no
        frontier clearance, updates only after ``step_length`` of travel. Beware: in a
        closed room this explorer never runs out of frontiers (see ``remember_scans``).
        """
        values: dict[str, object] = {
            "use_scan_points": False,
            "landmark_merge_distance": 0.0,
            "remember_scans": False,
            "frontier_clearance": 0.0,
            "update_angle": math.inf,
        }
        values.update(overrides)
        return cls.paper(max_range, **values)


#: Beyond this LRF range (m) the factory detects frontiers on the grid boundary: indoors
#: a long beam rarely reaches maximum range, so the paper's five beams make none.
LONG_RANGE_M = 4.0
#: Caps of the range-scaled frontier quantities for long-range lasers (m): the paper's
#: real robot, with its 20 m LMS100, updates "after a meter forward" (Section 4.2).
MAX_STEP_LENGTH = 1.0
MAX_MERGE_DISTANCE = 0.5
MAX_BLACKLIST_RADIUS = 0.5
#: The factory's heading deadband (rad; ``RobotParams.heading_deadband``) for a short-range
#: laser: docs/results.md "Path smoothness and floor plans" has the deadbands measured on
#: the Table 2 maps. None for a long-range one: on the building plans it turned more per
#: metre, and in the 3.8 m corridor the robot touched a wall.
HEADING_DEADBAND = 0.25
#: The factory's first planner search radius (m) for a long-range laser
#: (``PlannerParams.planner_search_radius``).
LONG_RANGE_SEARCH_RADIUS = 8.0


def explore_params_for(
    *,
    max_range: float,
    fov: float,
    v_max: float,
    omega_max: float,
    dt: float,
    robot_radius: float,
    params: ExploreParams | None = None,
) -> ExploreParams:
    """The explorer's parameters for a robot and its laser (the one factory).

    Without ``params``: ``ExploreParams.paper(max_range)`` with the robot's ``v_max``,
    ``omega_max``, ``dt`` and ``robot_radius``, and these extensions on: ``use_planner``
    (paths through the known free space), ``path_repulsion="lateral"`` with
    ``path_repulsion_gain=0`` (on a planned path only an obstacle's capped disc pushes),
    ``path_smoothing`` (straight segments instead of the grid staircase) and
    ``turn_cost=3`` m/rad (goal order favours what lies ahead) and, for the paper's
    short range, ``heading_deadband`` = :data:`HEADING_DEADBAND` (no steering for a
    heading error below 0.25 rad, about 14 degrees) and ``grid_finish`` (once the beam
    frontiers run out, the pockets on the planner grid's boundary: a strip along a wall
    behind a post, the space behind the start), with no look-around turn at the start
    (``initial_turn = 0``: the grid finish visits what it would have shown, and the half
    turn was about 0.14 rad/m of the Table 2 runs' heading change). For a long-range laser
    (beyond :data:`LONG_RANGE_M`, e.g. the LMS100's 20 m) the range-scaled step length,
    merge distance and blacklist radius are capped (:data:`MAX_STEP_LENGTH` ...),
    frontiers come from the grid boundary (``frontier_source="grid"``), the robot looks
    all round at the start (``initial_turn = 2 pi - fov``, pi for a 180-degree LRF) and the planner
    searches outward from the robot only as far as it needs
    (``planner_search_radius``); for the paper's
    1.10 m nothing changes.
    With ``params``: those, with ``v_max`` / ``omega_max`` lowered to the robot's limits
    if larger (the env would clip a faster command) and ``dt`` / ``robot_radius`` taken
    from the robot.
    """
    if params is None:
        long_range = float(max_range) > LONG_RANGE_M
        return ExploreParams.paper(
            float(max_range),
            step_length=min(STEP_FRACTION * float(max_range), MAX_STEP_LENGTH),
            merge_distance=min(MERGE_FRACTION * float(max_range), MAX_MERGE_DISTANCE),
            blacklist_radius=min(BLACKLIST_FRACTION * float(max_range), MAX_BLACKLIST_RADIUS),
            frontier_source="grid" if long_range else "beams",
            planner_search_radius=LONG_RANGE_SEARCH_RADIUS if long_range else 0.0,
            use_planner=True,
            initial_turn=max(0.0, 2.0 * math.pi - float(fov)) if long_range else 0.0,
            path_repulsion="lateral",
            path_repulsion_gain=0.0,
            path_smoothing=True,
            turn_cost=3.0,
            grid_finish=not long_range,
            heading_deadband=0.0 if long_range else HEADING_DEADBAND,
            v_max=float(v_max),
            omega_max=float(omega_max),
            dt=float(dt),
            robot_radius=float(robot_radius),
        )
    if not isinstance(params, ExploreParams):
        raise ValueError(f"explore params must be an ExploreParams, got {params!r}")
    return replace(
        params,
        v_max=min(params.v_max, float(v_max)),
        omega_max=min(params.omega_max, float(omega_max)),
        dt=float(dt),
        robot_radius=float(robot_radius),
    )


def explore_params_for_world(world_config, params: ExploreParams | None = None) -> ExploreParams:
    """:func:`explore_params_for` from a :class:`acslam_gym.world.WorldConfig`: its LRF's
    range and field of view, its robot's ``v_max``, ``omega_max`` and ``radius``, its
    ``dt``."""
    lp, rp = world_config.lidar, world_config.robot
    return explore_params_for(
        max_range=lp.max_range,
        fov=lp.fov,
        v_max=rp.v_max,
        omega_max=rp.omega_max,
        dt=world_config.dt,
        robot_radius=rp.radius,
        params=params,
    )
