"""Frontier exploration (Section 4) driven by the potential field (Section 5), numpy only.

:class:`ExplorerCore` is the whole autonomous explorer of the paper as one object: per
control step it takes what the robot *knows* (the SLAM estimate: pose and landmark
positions) and the raw scan, and returns a ``(v, omega)`` command in SI units, a ``done``
flag (no frontier left) and its state for drawing (frontiers, goal, field vectors).

One control step (:meth:`ExplorerCore.step`):

0. extension ``initial_turn`` (default 0: off): first turn on the spot counter-clockwise
   at ``omega_max`` until the estimated heading has turned ``initial_turn`` (at most twice
   the steps that takes), with frontier updates every ``update_angle`` and a forced one at
   the end; a 180-degree LRF sees all round after a half turn. The paper's frontiers point
   only along free beams, so the space behind the start is otherwise never looked at when
   walls bound it;

1. frontier update if due (:meth:`FrontierMap.update`: first step, every ``step_length``
   of travel, or a turn of ``update_angle``);
2. every kept frontier within ``reach_radius = r_G + goal_tolerance`` of the estimated
   position is reached and removed;
3. goal = the candidate the *selector* picks (:class:`GoalChoice`, default
   :func:`nearest_selector`: the nearest kept frontier, Section 5), asked at every frontier
   update (``rechoose="update"``, the paper) or only when the goal is gone
   (``rechoose="event"``: reached, covered, given up, or :meth:`ExplorerCore.request_choice`)
   and whenever the current goal disappears; between decisions the goal is kept;
4. if no frontier is left, one forced update with the current scan; if there is still none,
   exploration is done (``done=True``, zero command, latched until :meth:`reset`);
   extension ``grid_finish`` (with ``use_planner`` and the beam frontiers): before that,
   the planner grid's boundary frontiers are taken (goal reason ``"finish"``), those
   within ``blacklist_radius`` of the robot given up, and exploration is done only when
   none is left. If no goal was ever chosen (a start facing walls, whose scan has no
   free beam and no grid boundary away from the robot) and no turn on the spot ran, the
   robot first turns as in step 0 by ``2 pi - fov`` (a half turn for a 180-degree LRF)
   and looks again: the space behind it has not been seen;
5. stall rule (local minima and oscillation): the controller keeps a reference distance
   to the current goal (its distance when chosen); a step that ends more than
   ``stall_progress`` closer than the reference makes its distance the new reference and
   resets the count, any other step counts as stalled. After
   ``stall_steps = ceil(stall_time / dt)`` stalled steps in a row a frontier update is
   forced (if none ran this step); if the goal survives it (the scan does not cover it)
   it is given up (blacklisted, :meth:`FrontierMap.give_up`); either way the next nearest
   frontier is chosen.
   Bound: a goal is abandoned at most ``stall_steps`` control steps after the last step
   that brought the robot ``stall_progress`` closer to it, and a single goal is pursued
   for at most ``(floor(d0 / stall_progress) + 1) * stall_steps`` steps, ``d0`` being the
   distance at which it was chosen;
6. field = attraction to the goal (Eq. 17-18) + repulsion of the estimated landmarks
   (Eq. 19-20; copies closer than ``landmark_merge_distance`` merged first, extension,
   :func:`merge_landmarks`) + repulsion of the scan's hit points that are not on an
   estimated landmark (extension, :func:`wall_points`), summed (Eq. 21-22), and
   converted to ``(v, omega)`` (:func:`to_velocity_command`).

Extension ``params.use_planner`` (:mod:`.planner`): the scans of the frontier updates also
build a grid of the known free space and walls; after each update the frontiers on a known
obstacle are removed (:func:`discard_on_obstacles`); at step 3 the goal is the frontier
with the cheapest path through it (the straight-line nearest if none has a path), the path
is re-planned at least every ``replan_steps`` steps, the attraction of Eq. 17-18 aims at a
look-ahead point on the path with the magnitude for the remaining path length
(:func:`~.potential_field.attractive_along`), and the stall rule of step 5 measures
progress along the path. At a stall, after the forced update, the path is re-planned once
per goal: if the goal now has a path (the forced update showed a way around), it is kept
(event ``"replanned"``) and the stall count starts again; the bound of step 5 then applies
at most twice per goal, the second time from the remaining path length.

Goal selection is the one hook: :meth:`ExplorerCore.step` asks ``selector(choice)`` for an
index into :attr:`GoalChoice.frontiers` (the candidates in the paper's order, nearest
first), and :meth:`ExplorerCore.begin` runs the same step as a generator that *yields* the
:class:`GoalChoice` and takes the index back by ``send``. The scripted explorer
(:class:`acslam_gym.agents.explorer.FrontierExplorer`) uses :meth:`step`; the
frontier-choice env (``ACSLAMFrontierChoice-v0``) suspends at each yield and hands the
choice to the agent, so its slot 0 is the scripted explorer's goal by construction.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frontiers import (
    FrontierMap,
    hit_points_validated,
    validate_pose,
    validate_scan,
    wrap_scalar,
)
from .params import ExploreParams
from .planner import GridPlanner, PathGeometry, Plan
from .potential_field import (
    attractive,
    attractive_along,
    field_on_grid,
    repulsive,
    repulsive_points,
    to_velocity_command,
)

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Event names reported in :attr:`ExploreState.events`.
EVENT_REACHED = "reached"
EVENT_GAVE_UP = "gave_up"
EVENT_COVERED = "covered"
EVENT_DONE = "done"
EVENT_REPLANNED = "replanned"

#: Why a goal is chosen, :attr:`GoalChoice.reason`.
CHOICE_REASONS = ("start", "update", "reached", "covered", "gave_up", "request", "finish")
#: When the selector is asked (argument ``rechoose`` of :class:`ExplorerCore`).
RECHOOSE_MODES = ("update", "event")

_SAME_POINT = 1e-9


@dataclass(frozen=True)
class GoalChoice:
    """A goal decision: the kept frontiers as candidates, in the order of Section 5.

    Candidate ``0`` is the paper's goal: the nearest frontier (with ``use_planner`` the
    cheapest planned path; frontiers without a path last), ties by ``|bearing|`` then
    bearing (:meth:`FrontierMap.ordered`); with ``ExploreParams.turn_cost`` each candidate
    also costs that many metres per radian of bearing. A selector returns an index into these rows.

    Attributes:
        reason: why the goal is chosen, one of :data:`CHOICE_REASONS`: ``"start"`` (first
            goal), ``"update"`` (a frontier update, ``rechoose="update"``), ``"reached"``,
            ``"covered"`` (the goal vanished: the scan covered it or it lay on a known
            obstacle), ``"gave_up"`` (stalled and blacklisted), ``"request"``
            (:meth:`ExplorerCore.request_choice`), ``"finish"`` (the beam frontiers ran
            out and the grid's boundary gave the candidates, ``grid_finish``).
        pose: (3,) estimated pose.
        frontiers: (N, 2) candidate positions, world frame, N >= 1.
        index: (N,) row of each candidate in :attr:`FrontierMap.frontiers`.
        distances: (N,) straight-line distances (m).
        bearings: (N,) robot-frame bearings (rad).
        ages: (N,) frontier updates each has survived.
        path_distances: (N,) planned path costs (m), ``inf`` without a path; the straight
            distances without the planner.
        reachable: (N,) bool, a path exists (all True without the planner).
        plan: the :class:`Plan` of the candidates (rows in :attr:`index` order), or None.
        planner: the core's :class:`GridPlanner` (its known-area grid), or None.
    """

    reason: str
    pose: FloatArray
    frontiers: FloatArray
    index: NDArray[np.int64]
    distances: FloatArray
    bearings: FloatArray
    ages: NDArray[np.int64]
    path_distances: FloatArray
    reachable: NDArray[np.bool_]
    plan: Plan | None
    planner: GridPlanner | None

    def __len__(self) -> int:
        return int(self.frontiers.shape[0])

    def path(self, k: int) -> FloatArray | None:
        """The planned (P, 2) path to candidate ``k``, or None."""
        return None if self.plan is None else self.plan.path(int(self.index[k]))


#: A goal selector: returns the index of the chosen candidate, ``0 <= k < len(choice)``.
GoalSelector = Callable[[GoalChoice], int]


def nearest_selector(choice: GoalChoice) -> int:
    """The paper's rule (Section 5): the nearest candidate (along the path with the planner)."""
    return 0


@dataclass(frozen=True)
class ExploreState:
    """What the explorer knew and decided at one control step (for drawing and logging).

    Attributes:
        frontiers: (N, 2) kept frontiers after this step, world frame.
        ages: (N,) frontier updates each has survived.
        current: (M, 2) ``Frontier curr`` of the latest update.
        blacklist: (P, 2) given-up points.
        goal: (2,) the goal frontier, or None.
        field: (2,) the total field of Eq. 21-22 at the robot (m/s).
        attractive: (2,) goal term, Eq. 17-18.
        repulsive: (2,) sum of the landmark terms, Eq. 19-20.
        wall_repulsive: (2,) hit-point term (extension; zero when disabled).
        obstacles: (K, 2) the landmark positions used (after :func:`merge_landmarks`).
        hit_points: (H, 2) the scan's hit points in the world frame that are not on an
            estimated landmark (:func:`wall_points`); they feed the hit-point term.
        updated: whether a frontier update ran this step.
        events: what happened this step, in order (usually empty): ``"reached"`` (the
            goal was within ``reach_radius``), ``"covered"`` (stalled, and the forced update
            found the goal covered by the scan), ``"replanned"`` (stalled, and with
            ``use_planner`` the re-plan after the forced update found a path: the goal is
            kept for one more stall period, once per goal), ``"gave_up"`` (stalled and
            blacklisted),
            ``"done"`` (no frontier left; also reported on every later step).
        stall_count: stalled steps in a row for the current goal.
        n_reached: frontiers removed because the robot came within ``reach_radius`` (the
            goal or any other), since the last reset.
        n_given_up: goals given up (blacklisted) since the last reset.
        n_updates: frontier updates since the last reset.
        path: (P, 2) the planned path from the robot to the goal (``use_planner``), or None
            (no planner, or the goal has no path: the paper's straight attraction).
        waypoint: (2,) the point the attraction aims at: the path's look-ahead point, or
            the goal itself; None without a goal.
    """

    frontiers: FloatArray
    ages: NDArray[np.int64]
    current: FloatArray
    blacklist: FloatArray
    goal: FloatArray | None
    field: FloatArray
    attractive: FloatArray
    repulsive: FloatArray
    wall_repulsive: FloatArray
    obstacles: FloatArray
    hit_points: FloatArray
    updated: bool
    events: tuple[str, ...]
    stall_count: int
    n_reached: int
    n_given_up: int
    n_updates: int
    path: FloatArray | None = None
    waypoint: FloatArray | None = None


@dataclass(frozen=True)
class ExploreCommand:
    """The output of one control step: ``v`` (m/s), ``omega`` (rad/s), ``done``, ``state``.

    Unpacks as ``v, omega, done = command``.
    """

    v: float
    omega: float
    done: bool
    state: ExploreState

    def __iter__(self) -> Iterator[float | bool]:
        return iter((self.v, self.omega, self.done))

    def as_array(self) -> FloatArray:
        """``np.array([v, omega])``."""
        return np.array([self.v, self.omega])


def validate_landmarks(
    landmarks: ArrayLike | None,
    mask: ArrayLike | None = None,
    radii: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray | None]:
    """Return the used landmark positions (K, 2) (and their radii) after ``mask``.

    ``landmarks`` (L, 2) may hold NaN in rows that ``mask`` (L,) marks False (unused
    slots of a fixed-size observation); used rows must be finite.
    """
    if landmarks is None:
        return np.zeros((0, 2)), None
    lms = np.asarray(landmarks, dtype=np.float64)
    if lms.size == 0:
        lms = lms.reshape(0, 2)
    if lms.ndim != 2 or lms.shape[1] != 2:
        raise ValueError(f"est_landmarks must have shape (L, 2), got shape {lms.shape}")
    rad = None if radii is None else np.asarray(radii, dtype=np.float64).reshape(-1)
    if rad is not None and rad.shape != (lms.shape[0],):
        raise ValueError(f"landmark_radii must have shape ({lms.shape[0]},), got shape {rad.shape}")
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != (lms.shape[0],):
            raise ValueError(
                f"est_landmarks_mask must have shape ({lms.shape[0]},), got shape {m.shape}"
            )
        m = m.astype(bool)
        lms = lms[m]
        rad = None if rad is None else rad[m]
    if not np.isfinite(lms).all():
        raise ValueError(f"est_landmarks (used rows) must be finite, got {lms.tolist()!r}")
    return lms, rad


def merge_landmarks(
    landmarks: FloatArray,
    radii: FloatArray | None,
    position: ArrayLike,
    distance: float,
) -> tuple[FloatArray, FloatArray | None]:
    """Merge estimated landmarks closer than ``distance`` (m) into one obstacle each.

    Extension (``ExploreParams.landmark_merge_distance``): greedy, in order of distance
    from ``position`` (2,): a landmark is kept unless a kept one lies within ``distance``
    of it. Of each group the landmark nearest to the robot survives, so the strongest
    push of Eq. 19-20 is kept and copies of one post no longer add up. Ties keep the input
    order. Returns the kept landmarks (K', 2) (and their radii), nearest first.
    """
    n = landmarks.shape[0]
    if n < 2 or distance <= 0:
        return landmarks, radii
    p = np.asarray(position, dtype=np.float64)[:2]
    rel = landmarks - p
    order = np.argsort(np.hypot(rel[:, 0], rel[:, 1]), kind="stable")
    pts = landmarks[order]
    dx = pts[:, 0, None] - pts[None, :, 0]
    dy = pts[:, 1, None] - pts[None, :, 1]
    close = np.hypot(dx, dy) <= distance
    close.flat[:: n + 1] = False  # np.fill_diagonal
    with_close = close.any(axis=1).nonzero()[0]  # only landmarks with a close neighbour
    if with_close.size == 0:
        return pts, None if radii is None else radii[order]
    keep = np.ones(n, dtype=bool)
    for i in with_close:
        if keep[i]:
            keep &= ~close[i]
            keep[i] = True
    kept = order[keep]
    return landmarks[kept], None if radii is None else radii[kept]


def discard_on_obstacles(
    frontier_map: FrontierMap,
    planner: GridPlanner,
    landmarks: FloatArray,
    radii: FloatArray | None,
    params: ExploreParams,
) -> FloatArray:
    """Remove the kept frontiers that lie on a known obstacle; return them (R, 2).

    Extension (with ``use_planner``, run after every frontier update): a frontier within
    ``frontier_clearance`` of a wall hit of any update scan (:meth:`GridPlanner.near_obstacle`)
    or of an estimated landmark's surface marks an obstacle, not unknown space. It can be
    neither reached (the robot cannot get within ``reach_radius`` of it) nor covered (Fig. 7
    needs ``coverage_margin`` of free beam beyond it), so it would only go after a stall and
    a give-up. ``frontier_clearance = 0`` disables this.
    """
    if not len(frontier_map) or params.frontier_clearance <= 0:
        return np.zeros((0, 2))
    on = planner.near_obstacle(frontier_map.frontiers, params.frontier_clearance, landmarks, radii)
    if not on.any():
        return np.zeros((0, 2))
    removed = frontier_map.discard(on)
    logger.debug("%d frontiers on known obstacles removed", len(removed))
    return removed


def wall_points(
    hits: FloatArray, landmarks: FloatArray, radii: FloatArray | None, params: ExploreParams
) -> FloatArray:
    """The scan hit points not explained by an estimated landmark (the walls).

    A hit point within ``landmark radius + obstacle_margin`` of an estimated landmark is
    on that landmark, which Eq. 19-20 already repels; keeping it in the hit-point term too
    would count the landmark twice. Returns (H', 2).
    """
    if hits.shape[0] == 0 or landmarks.shape[0] == 0:
        return hits
    rad = params.landmark_radius if radii is None else radii
    tol = np.asarray(rad, dtype=np.float64) + params.obstacle_margin
    dx = hits[:, 0, None] - landmarks[None, :, 0]
    dy = hits[:, 1, None] - landmarks[None, :, 1]
    on_landmark = (np.hypot(dx, dy) <= tol).any(axis=1)
    return hits[~on_landmark]


def field_terms(
    pose: FloatArray,
    goal: FloatArray | None,
    waypoint: FloatArray | None,
    remaining: float,
    landmarks: FloatArray,
    radii: FloatArray | None,
    hits: FloatArray,
    params: ExploreParams,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Eq. 17-22 at the robot: (field, attractive, repulsive, wall repulsive), each (2,).

    The attraction pulls towards ``goal`` (Eq. 17-18; none without a goal), or along a
    planned path towards its aim point ``waypoint`` with ``remaining`` metres still to go;
    the landmarks repel (Eq. 19-20, per-landmark ``radii`` if given) and, with
    ``use_scan_points``, the scan's wall hits (extension). At a landmark's or hit's centre
    the "away" direction is backwards along the heading.
    """
    pos = pose[:2]
    fallback = np.array([-np.cos(pose[2]), -np.sin(pose[2])])  # back off the way we came
    if goal is None:
        att = attractive(pos, None, params)
    elif waypoint is not None:
        att = attractive_along(pos, waypoint, remaining, params, goal=goal)
    else:
        att = attractive(pos, goal, params)
    rep = repulsive(pos, landmarks, params, radii=radii, fallback=fallback)
    wall = (
        repulsive_points(pos, hits, params, fallback=fallback)
        if params.use_scan_points
        else np.zeros(2)
    )
    if waypoint is not None and params.path_repulsion == "lateral":
        # on a planned path: keep the sideways part of the push (scaled by
        # path_repulsion_gain), drop what brakes the pull
        n = float(np.hypot(att[0], att[1]))
        if n > 1e-12:
            u = att / n
            push = rep + wall
            along = float(push[0] * u[0] + push[1] * u[1])
            ramp = max(params.beta * params.s_O, params.beta_W * params.s_W)
            # only the ramps steer; inside an obstacle's capped disc the full push stays
            if float(np.hypot(push[0], push[1])) <= ramp:
                side = push - min(along, 0.0) * u
                return att + params.path_repulsion_gain * side, att, rep, wall
    return att + rep + wall, att, rep, wall  # Eq. 21-22


class ExplorerCore:
    """The paper's explorer: frontiers (Section 4) + potential field (Section 5).

    Args:
        params: all parameters; default :class:`ExploreParams` (the paper preset, 1.10 m).

    Usage::

        core = ExplorerCore(ExploreParams.paper(max_range=1.10))
        cmd = core.step(est_pose, est_landmarks, ranges, angles, max_range)
        v, omega, done = cmd
    """

    def __init__(
        self,
        params: ExploreParams | None = None,
        selector: GoalSelector | None = None,
        rechoose: str = "update",
    ) -> None:
        self.params = params if params is not None else ExploreParams()
        if rechoose not in RECHOOSE_MODES:
            raise ValueError(f"rechoose must be one of {RECHOOSE_MODES}, got {rechoose!r}")
        if selector is not None and not callable(selector):
            raise ValueError(f"selector must be callable(GoalChoice) -> int, got {selector!r}")
        self.selector: GoalSelector = selector if selector is not None else nearest_selector
        self.rechoose = rechoose
        self.frontier_map = FrontierMap(self.params)
        self.planner = GridPlanner(self.params)
        self.reset()

    def reset(self) -> None:
        """Start a new exploration: no frontiers, no blacklist, not done."""
        self.frontier_map.reset()
        self.planner.reset()
        self._goal: FloatArray | None = None
        self._path: FloatArray | None = None
        self._path_geometry: PathGeometry | None = None
        self._waypoint: FloatArray | None = None
        self._remaining = np.inf
        self._since_plan = 0
        self._rescued = False
        self._want_choice = False
        self._chosen: tuple[int, FloatArray] | None = None
        self._last_choice: GoalChoice | None = None
        self._pose: FloatArray | None = None
        prm = self.params
        self._turn_heading: float | None = None
        self._start_turn(float(prm.initial_turn))
        self._turned = prm.initial_turn > 0  # a turn on the spot ran (or will) this episode
        self._best = np.inf
        self._stall = 0
        self._done = False
        self._n_reached = 0
        self._n_given_up = 0
        self._n_steps = 0
        self._state: ExploreState | None = None
        self._last_inputs: tuple[FloatArray, FloatArray | None, FloatArray] | None = None

    # -------------------------------------------------------------- read-only views
    @property
    def done(self) -> bool:
        """True once no frontier is left (latched until :meth:`reset`)."""
        return self._done

    @property
    def goal(self) -> FloatArray | None:
        """The current goal frontier (2,), or None."""
        return None if self._goal is None else self._goal.copy()

    @property
    def state(self) -> ExploreState | None:
        """The state of the last step, or None before the first."""
        return self._state

    @property
    def n_steps(self) -> int:
        """Control steps since the last reset."""
        return self._n_steps

    # -------------------------------------------------------------- helpers
    def _goal_present(self) -> bool:
        return self._goal is not None and self.frontier_map.contains(self._goal, _SAME_POINT)

    def _update(
        self, pose: FloatArray, r: FloatArray, a: FloatArray, mr: float, force: bool = False
    ) -> bool:
        """Frontier update if due (or forced); its scan also feeds the planner's grid."""
        fm = self.frontier_map
        updated = fm.update_validated(pose, r, a, mr, force=force)
        if updated and self.params.use_planner:
            self.planner.add_scan(pose, r, a, mr)
            lms, radii, _ = self._last_inputs
            if self.params.frontier_source == "grid":
                prm = self.params
                fm.replace_with(self.planner.boundary_frontiers(
                    prm.grid_frontier_min_size, prm.robot_radius + prm.frontier_clearance))
            discard_on_obstacles(fm, self.planner, lms, radii, self.params)
        return updated

    def candidates(
        self, pose: ArrayLike | None = None, reason: str = "request"
    ) -> GoalChoice | None:
        """The kept frontiers as a :class:`GoalChoice` (candidate 0 = the paper's goal), or
        None if there is none; ``pose`` defaults to the last step's estimate."""
        fm = self.frontier_map
        if not len(fm) or self._last_inputs is None:
            return None
        pose = self._pose if pose is None else validate_pose(pose)
        rel = fm.relative(pose)
        order = fm.ordered(pose)  # the straight-line order (tie-break)
        plan = None
        if self.params.use_planner:
            lms, radii, hits = self._last_inputs
            plan = self.planner.plan(pose, fm.frontiers, lms, radii, hits, want=())
            path_d = plan.distances
            key = path_d + self.params.turn_cost * np.abs(rel[:, 1])
            # cheapest path first (stable: ties and the unreachable keep the straight order)
            order = order[np.argsort(key[order], kind="stable")]
            path_d = path_d[order]
            reachable = np.isfinite(path_d)
            self._since_plan = 0
        else:
            if self.params.turn_cost > 0:
                key = rel[:, 0] + self.params.turn_cost * np.abs(rel[:, 1])
                order = order[np.argsort(key[order], kind="stable")]
            path_d = rel[order, 0]
            reachable = np.ones(order.size, dtype=bool)
        return GoalChoice(
            reason=reason,
            pose=pose.copy(),
            frontiers=fm.frontiers[order],
            index=order,
            distances=rel[order, 0],
            bearings=rel[order, 1],
            ages=fm.ages[order],
            path_distances=path_d,
            reachable=reachable,
            plan=plan,
            planner=self.planner if self.params.use_planner else None,
        )

    def _choose(self, pose: FloatArray, reason: str) -> Generator[GoalChoice, int, None]:
        """Goal = the selector's pick among :meth:`candidates` (yielded to the caller of
        :meth:`begin`); None if no frontier is left. With ``use_planner`` the goal's path
        is the planned one (None when it has no path: the paper's straight attraction)."""
        fm = self.frontier_map
        if (
            self._chosen is not None
            and self._chosen[0] == self._n_steps
            and self._goal_present()
            and np.array_equal(self._chosen[1], fm.frontiers)
        ):
            return  # chosen this step already, nothing changed since
        choice = self.candidates(pose, reason)
        self._want_choice = False
        if choice is None:
            new_goal, path = None, None
        else:
            self._last_choice = choice
            k = yield choice
            if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) or not (
                0 <= int(k) < len(choice)
            ):
                raise ValueError(
                    f"the goal selector must return a candidate index in 0..{len(choice) - 1}, "
                    f"got {k!r}"
                )
            k = int(k)
            new_goal = choice.frontiers[k].copy()
            path = choice.path(k) if choice.reachable[k] and choice.plan is not None else None
            self._chosen = (self._n_steps, fm.frontiers.copy())
        changed = (
            new_goal is None
            or self._goal is None
            or float(np.hypot(*(new_goal - self._goal))) > _SAME_POINT
        )
        self._goal = new_goal
        self._path = path if new_goal is not None else None
        if changed:
            self._best = np.inf
            self._stall = 0
            self._rescued = False

    def request_choice(self) -> None:
        """Ask the selector again at the next step (reason ``"request"``), even if the goal
        is still there; choosing the same goal keeps its stall count."""
        self._want_choice = True

    def _grid_sweep(self, pose: FloatArray) -> bool:
        """Extension ``grid_finish``: the planner grid's boundary frontiers become the kept
        ones (there are no others); those within ``blacklist_radius`` of the robot, whose
        scan from here is in the grid already, are given up. True if any is kept."""
        prm = self.params
        fm = self.frontier_map
        fm.replace_with(self.planner.boundary_frontiers(
            prm.grid_finish_min_size, prm.robot_radius + prm.frontier_clearance))
        lms, radii, _ = self._last_inputs
        discard_on_obstacles(fm, self.planner, lms, radii, prm)
        if len(fm):
            near = fm.frontiers[np.hypot(*(fm.frontiers - pose[:2]).T) <= prm.blacklist_radius]
            for q in near:
                fm.give_up(q)
        return len(fm) > 0

    def _start_turn(self, angle: float) -> None:
        """A turn on the spot by ``angle`` (rad; 0: none), counted by :meth:`_look_around`
        and bounded by twice the steps a turn at ``omega_max`` needs (+1 for the first
        step)."""
        prm = self.params
        self._turned = True
        self._turn_left = angle
        self._turn_heading = None
        self._turn_steps_left = (
            int(math.ceil(2.0 * self._turn_left / (prm.omega_max * prm.dt))) + 1
            if self._turn_left > 0
            else 0
        )

    def _look_around(self, pose: FloatArray) -> bool:
        """Extension ``initial_turn``: True while the initial turn on the spot runs (and at
        the step that ends it); counts the turned angle from the estimated heading."""
        if self._turn_left <= 0 and self._turn_steps_left <= 0:
            return False
        if self._turn_heading is not None:
            self._turn_left -= abs(wrap_scalar(float(pose[2]) - self._turn_heading))
        self._turn_heading = float(pose[2])
        self._turn_steps_left -= 1
        if self._turn_steps_left <= 0:  # bound: the estimate does not follow the turn
            self._turn_left = 0.0
        if self._turn_left <= 0:
            self._turn_steps_left = 0
        return True

    def _rescue(self, pose: FloatArray) -> bool:
        """Stalled (``use_planner``): re-plan once per goal with what the forced update
        showed; if the goal now has a path, pursue it for one more stall period."""
        if not self.params.use_planner or self._rescued:
            return False
        self._replan(pose)
        if self._path is None:
            return False
        self._rescued = True
        self._best = np.inf
        self._stall = 0
        logger.debug("stalled on frontier %s: re-planned", self._goal.round(3).tolist())
        return True

    def _replan(self, pose: FloatArray) -> None:
        """Refresh the path to the current goal (``use_planner``), keeping the goal."""
        fm = self.frontier_map
        self._since_plan = 0
        if self._goal is None or not len(fm):
            self._path = None
            return
        frontiers = fm.frontiers
        i = int(np.argmin(np.hypot(*(frontiers - self._goal).T)))
        lms, radii, hits = self._last_inputs
        plan = self.planner.plan(pose, frontiers, lms, radii, hits, want=[i])
        self._path = plan.paths[i]

    def _progress_distance(self, pose: FloatArray) -> float:
        """Distance still to go to the goal: along the path if there is one, else
        straight; also sets the attraction's aim point (:attr:`ExploreState.waypoint`)."""
        if self._goal is None:
            self._waypoint = None
            self._remaining = np.inf
            return np.inf
        if self._path is not None:
            geom = self._path_geometry
            if geom is None or geom.path is not self._path:
                geom = self._path_geometry = PathGeometry(self._path)
            point, remaining = geom.lookahead(pose[:2], self.params.planner_lookahead)
            self._waypoint, self._remaining = point, remaining
            return remaining
        d = float(np.hypot(*(self._goal - pose[:2])))
        self._waypoint, self._remaining = self._goal.copy(), d
        return d

    def _reach(self, pose: FloatArray) -> bool:
        """Remove the frontiers within ``reach_radius``; True if the goal was among them."""
        removed = self.frontier_map.remove_within(pose[:2], self.params.reach_radius)
        self._n_reached += int(removed.shape[0])
        if self._goal is None or removed.shape[0] == 0:
            return False
        return bool(np.any(np.hypot(*(removed - self._goal).T) <= _SAME_POINT))

    # -------------------------------------------------------------- the control step
    def step(
        self,
        est_pose: ArrayLike,
        est_landmarks: ArrayLike | None,
        ranges: ArrayLike,
        angles: ArrayLike,
        max_range: float,
        *,
        landmarks_mask: ArrayLike | None = None,
        landmark_radii: ArrayLike | None = None,
    ) -> ExploreCommand:
        """One control step; see the module docstring for the sequence. Goals are picked
        by :attr:`selector`.

        Args:
            est_pose: (3,) estimated pose ``(x, y, theta)`` (SLAM frame).
            est_landmarks: (L, 2) estimated landmark positions (the obstacles of Eq. 19-20).
            ranges: (B,) scan ranges (m); ``max_range`` where nothing was hit.
            angles: (B,) beam angles in the robot frame (rad).
            max_range: LRF range (m).
            landmarks_mask: optional (L,) bool, which rows of ``est_landmarks`` are used.
            landmark_radii: optional (L,) landmark radii (m) for a per-landmark ``r_O``.

        Returns:
            :class:`ExploreCommand` with ``v`` (m/s), ``omega`` (rad/s), ``done`` and the
            :class:`ExploreState`.
        """
        gen = self.begin(est_pose, est_landmarks, ranges, angles, max_range,
                         landmarks_mask=landmarks_mask, landmark_radii=landmark_radii)
        return run_step(gen, self.selector)

    def begin(
        self,
        est_pose: ArrayLike,
        est_landmarks: ArrayLike | None,
        ranges: ArrayLike,
        angles: ArrayLike,
        max_range: float,
        *,
        landmarks_mask: ArrayLike | None = None,
        landmark_radii: ArrayLike | None = None,
    ) -> Generator[GoalChoice, int, ExploreCommand]:
        """:meth:`step` as a generator: it yields a :class:`GoalChoice` whenever a goal is
        to be chosen, takes the chosen candidate's index by ``send``, and returns the
        :class:`ExploreCommand` (``StopIteration.value``; :func:`run_step` drives it).
        Arguments as :meth:`step`; they are validated before the first yield."""
        prm = self.params
        pose = validate_pose(est_pose)
        lms, radii = validate_landmarks(est_landmarks, landmarks_mask, landmark_radii)
        lms, radii = merge_landmarks(lms, radii, pose, prm.landmark_merge_distance)
        r, a, mr = validate_scan(ranges, angles, max_range)
        hits = wall_points(
            hit_points_validated(pose, r, a, mr, prm.max_range_tol), lms, radii, prm
        )
        return self._run(pose, lms, radii, hits, r, a, mr)

    def _run(
        self,
        pose: FloatArray,
        lms: FloatArray,
        radii: FloatArray | None,
        hits: FloatArray,
        r: FloatArray,
        a: FloatArray,
        mr: float,
    ) -> Generator[GoalChoice, int, ExploreCommand]:
        prm = self.params
        self._n_steps += 1
        self._last_inputs = (lms, radii, hits)
        self._pose = pose

        if self._done:
            return self._finish(pose, lms, radii, hits, updated=False, events=[EVENT_DONE])

        fm = self.frontier_map
        events: list[str] = []
        had_goal = self._goal is not None
        if self._look_around(pose):
            # extension: turn on the spot first (frontier updates every update_angle)
            updated = self._update(pose, r, a, mr)
            self._reach(pose)
            if self._turn_left > 0:
                return self._finish(pose, lms, radii, hits, updated=updated, events=[],
                                    turning=True)
            updated = self._update(pose, r, a, mr, force=True) or updated
            self._reach(pose)
            yield from self._choose(pose, "start")
            had_goal = self._goal is not None
        else:
            updated = self._update(pose, r, a, mr)
        if self._reach(pose):
            events.append(EVENT_REACHED)
        present = self._goal_present()
        if not present:
            reason = (
                "reached" if EVENT_REACHED in events
                else "covered" if had_goal
                else "start"
            )
            yield from self._choose(pose, reason)
        elif self._want_choice:
            yield from self._choose(pose, "request")
        elif updated:
            if self.rechoose == "update":
                yield from self._choose(pose, "update")
            elif prm.use_planner:
                self._replan(pose)

        if len(fm) == 0 and not updated:
            # the last frontier went between updates: look once more with this scan
            updated = self._update(pose, r, a, mr, force=True)
            self._reach(pose)
            yield from self._choose(pose, "covered")

        if prm.use_planner and self._goal is not None:
            self._since_plan += 1
            if self._since_plan >= prm.replan_steps:
                self._replan(pose)

        if self._goal is not None:
            d = self._progress_distance(pose)
            if d < self._best - prm.stall_progress:
                self._best = d
                self._stall = 0
            else:
                self._stall += 1
            if self._stall >= prm.stall_steps:
                # look once more first: a forced update deletes the goal if the scan now
                # covers it (Fig. 7), which is not a failure
                if not updated:
                    updated = self._update(pose, r, a, mr, force=True)
                    self._reach(pose)
                if self._goal_present() and self._rescue(pose):
                    events.append(EVENT_REPLANNED)
                elif self._goal_present():
                    logger.info(
                        "stalled %d steps on frontier %s at %.3f m: giving it up",
                        self._stall,
                        self._goal.round(3).tolist(),
                        d,
                    )
                    fm.give_up(self._goal)
                    self._n_given_up += 1
                    events.append(EVENT_GAVE_UP)
                else:
                    events.append(EVENT_COVERED)
                if EVENT_REPLANNED not in events:
                    self._goal = None
                    reason = "gave_up" if EVENT_GAVE_UP in events else "covered"
                    yield from self._choose(pose, reason)
                    if len(fm) == 0:
                        updated = self._update(pose, r, a, mr, force=True) or updated
                        self._reach(pose)
                        yield from self._choose(pose, reason)

        if self._goal is None and prm.grid_finish and prm.frontier_source == "beams":
            # extension grid_finish: the beam frontiers ran out; the grid's boundary next
            if not updated:
                updated = self._update(pose, r, a, mr, force=True)
                self._reach(pose)
            if self._grid_sweep(pose):
                yield from self._choose(pose, "finish")

        if self._goal is None and self._last_choice is None and not self._turned:
            # nothing was ever found to explore and the robot has not looked behind it
            self._start_turn(max(0.0, 2.0 * math.pi - abs(float(a[-1] - a[0]))))
            if self._look_around(pose):
                return self._finish(pose, lms, radii, hits, updated=updated, events=events,
                                    turning=True)

        self._progress_distance(pose)  # aim point for the field (goal may have changed)
        if self._goal is None:
            self._done = True
            logger.info(
                "exploration done after %d steps: %d reached, %d given up, %d updates",
                self._n_steps,
                self._n_reached,
                self._n_given_up,
                fm.n_updates,
            )
            events.append(EVENT_DONE)
        return self._finish(pose, lms, radii, hits, updated=updated, events=events)

    def _finish(
        self,
        pose: FloatArray,
        lms: FloatArray,
        radii: FloatArray | None,
        hits: FloatArray,
        *,
        updated: bool,
        events: list[str],
        turning: bool = False,
    ) -> ExploreCommand:
        prm = self.params
        goal = None if self._done else self._goal
        along = self._waypoint if self._path is not None else None
        field, att, rep, wall = field_terms(pose, goal, along, self._remaining, lms, radii,
                                            hits, prm)
        if self._done:
            v, omega = 0.0, 0.0
        elif turning:
            v, omega = 0.0, prm.omega_max  # initial look-around, counter-clockwise
        else:
            v, omega = to_velocity_command(field[0], field[1], pose, prm)
        fm = self.frontier_map
        self._state = ExploreState(
            frontiers=fm.frontiers,
            ages=fm.ages,
            current=fm.current,
            blacklist=fm.blacklist,
            goal=self.goal,
            field=field,
            attractive=att,
            repulsive=rep,
            wall_repulsive=wall,
            obstacles=lms.copy(),
            hit_points=hits,
            updated=updated,
            events=tuple(events),
            stall_count=self._stall,
            n_reached=self._n_reached,
            n_given_up=self._n_given_up,
            n_updates=fm.n_updates,
            path=None if self._done or self._path is None else self._path.copy(),
            waypoint=None if self._done or self._waypoint is None else self._waypoint.copy(),
        )
        return ExploreCommand(v=v, omega=omega, done=self._done, state=self._state)

    # -------------------------------------------------------------- drawing
    def field_grid(
        self, center: ArrayLike, half_width: float, n: int
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Eq. 21-22 on an ``n x n`` grid (Fig. 18) with the last step's goal, landmarks and
        hit points. With a planned path the attraction is drawn towards its aim point
        (:attr:`ExploreState.waypoint`). Returns ``X, Y, U, V`` (n, n) for ``quiver``."""
        if self._last_inputs is None:
            lms, radii, hits = np.zeros((0, 2)), None, np.zeros((0, 2))
        else:
            lms, radii, hits = self._last_inputs
        return field_on_grid(
            center,
            half_width,
            n,
            None if self._done else (self._waypoint if self._path is not None else self._goal),
            lms,
            self.params,
            hit_points=hits,
            radii=radii,
        )


def run_step(
    gen: Generator[GoalChoice, int, ExploreCommand], selector: GoalSelector
) -> ExploreCommand:
    """Drive one :meth:`ExplorerCore.begin` generator to its command, answering every
    :class:`GoalChoice` with ``selector``."""
    try:
        choice = next(gen)
        while True:
            choice = gen.send(selector(choice))
    except StopIteration as stop:
        return stop.value
