"""``ACSLAMFrontierChoice-v0``: choose which frontier to explore next (a macro-action env).

The env composes ``ACSLAMExplore-v0`` (:func:`acslam_gym.envs.explore.make_explore_env`:
the sensor env seen through the SLAM observation layer) with the one explorer of this
package, :class:`acslam_gym.explore.ExplorerCore` (frontiers of Section 4, potential field
of Section 5, the grid planner extension). The core runs every 0.1 s control step, with
SLAM underneath; whenever it asks for a goal (:meth:`ExplorerCore.begin` yields a
:class:`acslam_gym.explore.GoalChoice`) the macro step ends and the agent's next action
answers it. Slot ``i`` is candidate ``i`` of that choice, so slot 0 is the scripted
explorer's goal by construction.

Also here: :class:`ProceduralMapSeeds`, a wrapper that draws procedural map seeds from a
fixed range, and the disjoint seed ranges used for training, validation and testing.
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Generator
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from numpy.typing import NDArray

from acslam_gym.angles import wrap_angle
from acslam_gym.coverage import CoverageGrid
from acslam_gym.explore import (
    EVENT_GAVE_UP,
    EVENT_REACHED,
    ExploreCommand,
    ExploreParams,
    ExplorerCore,
    FrontierMap,
    GoalChoice,
    GridPlanner,
    explore_params_for_world,
    validate_scan,
)
from acslam_gym.explore.frontiers import validate_ranges
from acslam_gym.maps import DEFAULT_MAP, MapSpec
from acslam_gym.render import Overlay, OverlaySource
from acslam_gym.slam import SLAMParams

from .explore import make_explore_env
from .spaces import validate_max_steps

logger = logging.getLogger(__name__)

#: Procedural map seeds by purpose, as half-open ranges ``[low, high)``. They are disjoint:
#: a policy trained on ``TRAIN_MAP_SEEDS`` and selected on ``VALIDATION_MAP_SEEDS`` is
#: benchmarked on ``TEST_MAP_SEEDS``, maps it never saw.
TRAIN_MAP_SEEDS: tuple[int, int] = (0, 1_000_000)
VALIDATION_MAP_SEEDS: tuple[int, int] = (1_000_000, 1_001_000)
TEST_MAP_SEEDS: tuple[int, int] = (2_000_000, 2_001_000)

#: Outcomes of one macro step, reported in ``info["outcome"]``.
OUTCOMES = ("reached", "covered", "gave_up", "budget", "update", "coverage", "time_limit")
#: When a macro step hands control back to the agent (argument ``replan``).
REPLAN_MODES = ("goal", "update")
#: What ``step`` does with a masked slot (argument ``invalid_action``).
INVALID_ACTION_MODES = ("first", "wrap", "raise")

#: Features per frontier slot (columns of ``obs["frontiers"]``).
FRONTIER_FEATURES = (
    "x_r",
    "y_r",
    "distance",
    "bearing",
    "age",
    "gain",
    "path_distance",
    "reachable",
)
#: Entries of ``obs["map_summary"]``.
MAP_SUMMARY = (
    "known_fraction",
    "n_frontiers",
    "n_landmarks",
    *(f"unseen_sector_{i}" for i in range(8)),
)
N_SECTORS = 8

#: ExplorerCore's reasons for a goal decision that have another outcome name here.
_OUTCOME_OF_REASON = {"request": "budget", "start": "covered"}


class MaskedDiscrete(spaces.Discrete):
    """``Discrete(n)`` whose :meth:`sample` draws among the valid actions of its env.

    Generic code (``check_env``, random rollouts) calls ``action_space.sample()`` without a
    mask; this space then asks its env for the current action mask, so a sampled action is
    always a valid frontier slot. An explicit ``mask`` works as for ``Discrete``. The env
    link is a weak reference and is dropped when the space is copied or pickled (the copy
    is a plain ``Discrete`` in behaviour).
    """

    def __init__(self, n: int, seed: int | np.random.Generator | None = None) -> None:
        super().__init__(n, seed=seed)
        self._owner: weakref.ReferenceType | None = None

    def attach(self, env: ACSLAMFrontierChoiceEnv) -> None:
        """Make :meth:`sample` use ``env.action_masks()`` when no mask is given."""
        self._owner = weakref.ref(env)

    def sample(self, mask: NDArray[np.int8] | None = None, probability=None) -> np.int64:
        if mask is None and probability is None and self._owner is not None:
            env = self._owner()
            if env is not None and env._mask is not None and env._mask.any():
                mask = env._mask.astype(np.int8)
        return super().sample(mask=mask, probability=probability)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_owner"] = None
        return state

    def __repr__(self) -> str:
        return f"MaskedDiscrete({self.n})"


def _estimate_spec(spec: MapSpec) -> MapSpec:
    """An empty world of the map's size: the a-priori known arena for the estimated grid."""
    return MapSpec(
        name=f"{spec.name}-estimate",
        size=spec.size,
        walls=np.zeros((0, 4)),
        landmarks=np.zeros((0, 3)),
        start_pose=spec.start_pose,
    )


class ACSLAMFrontierChoiceEnv(gym.Env):
    """``ACSLAMFrontierChoice-v0``: choose which frontier to explore next (a macro-action env).

    ## Description
    Frontier-choice exploration: the robot of ``ACSLAMExplore-v0`` (differential drive,
    the paper's 180-degree 1.10 m LRF, ACSLAM running on its odometry and landmark
    observations) keeps the frontier set of Section 4 (``Frontier temp``, computed from the
    SLAM estimate, not the ground truth). At every step the agent chooses one of the up to
    ``K`` kept frontiers nearest to the estimated pose; the potential-field controller of
    Section 5 (attraction to the goal, repulsion from the estimated landmarks and the
    scan's hit points) then drives there. One step is a macro action of many 0.1 s control
    steps; SLAM, the frontier updates and the ground-truth coverage run at every control
    step. The paper's rule (always the nearest frontier) is slot 0.

    A macro step ends when the goal is *reached* (the robot within ``r_G +
    goal_tolerance``), when a frontier update finds it *covered* by the scan (Fig. 7), when
    the controller *gives it up* (no ``stall_progress`` of progress for ``stall_time``,
    after one forced update and, with the planner, one re-planned try: the rule of
    :class:`acslam_gym.explore.ExplorerCore`; the goal is blacklisted), when
    ``macro_step_budget`` control steps have passed (``"budget"``: the goal is kept unless
    the agent picks another), or when the episode ends (coverage threshold, control-step
    limit). The controller *is* ``ExplorerCore`` (no copy): the env only answers its goal
    decisions, so the stall counter is kept when the agent picks the same goal again, and
    always choosing slot 0 with ``replan="update"`` reproduces ``FrontierExplorer`` control
    step for control step (``tests/envs/test_frontier_choice.py`` checks it).

    ## Action Space
    ``Discrete(K)`` (``K = n_slots``, default 8): slot ``i`` is the ``i``-th kept frontier
    in a fixed order: by distance from the estimated position, then by ``|bearing|``, then
    by bearing (right before left); distances within 1e-6 m count as equal
    (:meth:`FrontierMap.ordered`). With the planner (``use_planner``, on by default as in
    ``FrontierExplorer``) the distance is the planned path length through the known free
    space and frontiers without a path come last (in straight-line order), so slot 0 is
    always the goal the scripted explorer would choose. Slots ``>= n_frontiers`` are
    masked. The mask is ``action_masks()`` (found by sb3-contrib's ``MaskablePPO``, also
    through ``SubprocVecEnv``), ``info["action_mask"]`` and ``obs["frontier_mask"]``.
    A masked slot is handled by ``invalid_action`` (so that RL libraries without action
    masking, e.g. plain SB3 ``PPO``, ``A2C`` and ``DQN``, can train on the env): by default
    (``"first"``) it is replaced by slot 0, the paper's nearest-frontier choice;
    ``"wrap"`` replaces slot ``i`` by slot ``i mod n`` (``n`` valid slots, so distinct
    masked slots map to distinct frontiers where possible); either way ``info``
    reports ``invalid_action=True``, the ``requested_slot`` and the ``slot`` executed,
    and the reward is lowered by ``invalid_action_penalty``. ``"raise"`` raises
    ``ValueError`` instead (for masked-action learners that must never choose one).
    Every ``a`` with ``action_space.contains(a)`` (an integer in ``0..K-1``) is thus
    accepted by ``step`` unless ``invalid_action="raise"``; a value outside ``0..K-1`` or
    not an integer always raises ``ValueError``. ``action_space.sample()`` draws among
    the valid slots (see :class:`MaskedDiscrete`).

    ## Observation Space
    A ``Dict`` of finite ``Box`` es (float32 unless noted):

    | key | shape | meaning |
    |-----|-------|---------|
    | ``frontiers`` | (K, 8) | per slot, see below; zero rows for masked slots |
    | ``frontier_mask`` | (K,) int8 | 1 where the slot holds a frontier |
    | ``est_pose`` | (3,) | the SLAM estimate ``(x, y, theta)`` (m, m, rad), world frame |
    | ``coverage`` | (1,) | ground-truth coverage so far, in [0, 1] (the env's metric) |
    | ``map_summary`` | (11,) | summary of the estimated map, see below |
    | ``budget_used`` | (1,) | control steps so far / ``max_control_steps`` |

    ``frontiers`` columns: ``x_r, y_r`` (m, robot frame of the estimated pose, x ahead, y
    left); ``distance`` (m, straight line); ``bearing`` (rad); ``age`` (frontier updates
    survived / ``age_scale``, capped at 1); ``gain`` (share of the disc of radius
    ``gain_radius`` around the frontier that the estimated map has not seen, in [0, 1]);
    ``path_distance`` (m, planned path length; the straight distance when there is no
    path or no planner); ``reachable`` (1 if the planner found a path, or without planner).

    ``map_summary``: ``known_fraction`` (seen share of the arena in the estimated map),
    ``n_frontiers / K`` (all kept frontiers, capped at 4), ``n_landmarks /
    max_map_landmarks`` (size of the SLAM map), then for 8 robot-frame sectors of 45
    degrees (the first starts behind the robot at bearing -pi, counter-clockwise) the
    unseen share of the estimated map within ``2 * max_range``.

    The *estimated map* is a ``map_resolution`` grid over the arena's bounding box (the
    map's size, known a priori like the paper's 500 x 500 px bitmap; the walls and
    landmarks inside are not used), marked seen where the scans cover it, placed at the
    *estimated* poses. It is the robot's own knowledge, not the ground-truth coverage.

    ## Rewards
    Per macro step: the newly seen free area (m^2, ground-truth coverage grid of
    ``ACSLAMSensors-v0``) minus ``collision_penalty`` per new contact (both summed over
    the control steps) minus ``distance_cost`` (default 0.1 m^2 per metre) times the
    distance driven (m, true path).

    ## Starting State
    The map's start pose (or ``options["start_pose"]``); with ``map="procedural"`` a new
    world per reset (``options["map_seed"]`` picks one). As ``FrontierExplorer``, the robot
    first turns on the spot by ``initial_turn`` if that is set (the factory's default for a
    long-range laser, ``2 pi - fov``; 0 for the paper's 1.10 m LRF, whose explorer visits
    the pockets behind it at the end, ``grid_finish``), making the first frontiers; these
    control steps count (``info["total_control_steps"]``, ``info["trace"]``). A map whose
    start shows no frontier raises ``RuntimeError``.

    ## Episode End
    ``terminated`` when no frontier is left (after one more forced frontier update with
    the last scan, as in ``ExplorerCore``) or when the ground-truth coverage reaches
    ``coverage_threshold``. ``truncated`` when ``max_control_steps`` control steps have
    passed (default 5000 = 500 s, the limit of ``ACSLAMExplore-v0``), and after
    ``max_steps`` macro steps (default 200), by the env itself: ``gym.make`` returns this
    env with no wrapper, so ``help(env)`` shows this card. The mask is never all False
    while an action is due: a state without frontiers is terminal. ``step()`` before the
    first ``reset()`` raises ``gymnasium.error.ResetNeeded``.

    ## Info
    ``action_mask`` (K,) int8, ``n_frontiers``, ``outcome`` (one of ``"reached"``,
    ``"covered"``, ``"gave_up"``, ``"budget"``, ``"update"``, ``"coverage"``,
    ``"time_limit"``; reset:
    ``"reset"``), ``goal`` (2,) the chosen frontier, ``slot`` (the slot executed),
    ``requested_slot`` (the action's slot), ``invalid_action`` (True when the requested
    slot was masked and replaced, see ``invalid_action``), ``control_steps`` (this macro step),
    ``total_control_steps``, ``distance_m`` (this macro step), ``new_area_m2``,
    ``coverage``, ``path_length`` (m), ``collisions``, ``sim_time`` (s), ``true_pose``,
    ``est_pose``, ``pose_error_m``, ``no_frontier`` (True when the episode ended for lack
    of frontiers), and with ``record_trace=True`` a ``trace`` dict of per-control-step
    ``coverage``, ``path_length`` and ``collisions`` arrays and the ``true_pose`` (N, 3)
    (one entry per control step of the macro step; at reset the state of the first scan
    followed by the turning steps).

    ## Arguments
    ``gym.make("ACSLAMFrontierChoice-v0", map="case1", noise="paper", n_slots=8,
    filter="acslam", distance_cost=0.1, macro_step_budget=300, max_control_steps=5000,
    coverage_threshold=0.99, collision_penalty=0.5, explore_params=None, gain_radius=None,
    map_resolution=0.1, age_scale=50, record_trace=False, replan="goal",
    invalid_action="first", invalid_action_penalty=0.0, max_steps=200, render_mode=None,
    **kwargs)``

    * ``map``, ``noise``, ``coverage_threshold``, ``collision_penalty``: as
      ``ACSLAMSensors-v0`` (``"procedural"`` draws a world per reset).
    * ``n_slots``: ``K``, the number of frontier slots.
    * ``render_mode``, ``render_size``: as ``ACSLAMSensors-v0``; the frame numbers the
      valid slots (0..K-1) next to their frontiers and shows the goal being pursued.
    * ``filter``, ``slam_params``, ``known_correspondence``, ``max_map_landmarks``: as
      ``ACSLAMExplore-v0``.
    * ``explore_params``: :class:`ExploreParams` of the frontiers and the controller;
      default that of ``FrontierExplorer``, from the same factory
      (:func:`acslam_gym.explore.explore_params_for_world`: ``ExploreParams.paper(max_range,
      use_planner=True, ...)`` with the robot's ``v_max``,
      ``omega_max``, ``radius`` and ``dt``). A given one gets the robot's ``dt`` and
      radius, and its speed limits lowered to the robot's.
    * ``gain_radius``: radius (m) of the gain disc; default the LRF range.
    * ``macro_step_budget``: control steps per macro step before it ends (``"budget"``).
    * ``max_steps``: macro steps per episode (``truncated`` at it), None for no limit but
      ``max_control_steps``. ``gym.make(id, max_episode_steps=N)`` adds Gymnasium's
      ``TimeLimit(N)`` around the env, which can shorten an episode but not lengthen it
      past ``max_steps``.
    * ``record_trace``: add per-control-step curves to ``info`` (for benchmarks).
    * ``replan``: ``"goal"`` (default): a macro step runs until the goal is reached,
      covered, given up or the budget is spent. ``"update"``: it also ends after every
      frontier update, so the agent re-decides whenever the frontier set changes; then the
      nearest-slot policy reproduces ``FrontierExplorer`` on ``ACSLAMExplore-v0`` control
      step for control step.
    * ``invalid_action``: ``"first"`` (default), ``"wrap"`` or ``"raise"``: what a masked
      slot does (see Action Space). ``invalid_action_penalty`` (>= 0, default 0):
      subtracted from the reward of a step whose slot was masked and replaced.

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        map: str | MapSpec = DEFAULT_MAP,
        noise: str = "paper",
        n_slots: int = 8,
        filter: str = "acslam",
        distance_cost: float = 0.1,
        macro_step_budget: int = 300,
        max_control_steps: int = 5000,
        coverage_threshold: float = 0.99,
        collision_penalty: float = 0.5,
        explore_params: ExploreParams | None = None,
        gain_radius: float | None = None,
        map_resolution: float = 0.1,
        age_scale: float = 50.0,
        record_trace: bool = False,
        replan: str = "goal",
        invalid_action: str = "first",
        invalid_action_penalty: float = 0.0,
        slam_params: SLAMParams | None = None,
        known_correspondence: bool = False,
        max_map_landmarks: int = 64,
        max_steps: int | None = 200,
        render_mode: str | None = None,
        **sensor_kwargs: Any,
    ) -> None:
        self.max_steps = validate_max_steps(max_steps)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        _check_int(n_slots, "n_slots", 1)
        _check_int(macro_step_budget, "macro_step_budget", 1)
        _check_int(max_control_steps, "max_control_steps", 1)
        if not (math.isfinite(distance_cost) and distance_cost >= 0):
            raise ValueError(f"distance_cost must be a finite number >= 0, got {distance_cost!r}")
        if not (math.isfinite(map_resolution) and map_resolution > 0):
            raise ValueError(f"map_resolution must be > 0 m, got {map_resolution!r}")
        if not (math.isfinite(age_scale) and age_scale > 0):
            raise ValueError(f"age_scale must be > 0, got {age_scale!r}")
        self._env = make_explore_env(
            filter=filter,
            slam_params=slam_params,
            known_correspondence=known_correspondence,
            max_map_landmarks=max_map_landmarks,
            map=map,
            noise=noise,
            coverage_threshold=coverage_threshold,
            collision_penalty=collision_penalty,
            render_mode=render_mode,
            **sensor_kwargs,
            max_steps=None,  # the control-step limit is max_control_steps, checked here
        )
        base = self._env.unwrapped
        lidar = base.world_config.lidar
        self.max_range = float(lidar.max_range)
        self.beam_angles = np.asarray(base.beam_angles, dtype=np.float64)
        # the beam angles as validate_scan returns them (wrapped), once
        self._angles = validate_scan(
            np.zeros_like(self.beam_angles), self.beam_angles, self.max_range
        )[1]
        self._angles.flags.writeable = False
        self.robot_params = base.world_config.robot
        self.dt = float(base.world_config.dt)
        explore_params = explore_params_for_world(base.world_config, explore_params)
        self.explore_params = explore_params
        if gain_radius is None:
            gain_radius = self.max_range
        if not (math.isfinite(gain_radius) and gain_radius > 0):
            raise ValueError(f"gain_radius must be > 0 m, got {gain_radius!r}")
        self.n_slots = int(n_slots)
        self.distance_cost = float(distance_cost)
        self.macro_step_budget = int(macro_step_budget)
        self.max_control_steps = int(max_control_steps)
        self.gain_radius = float(gain_radius)
        self.map_resolution = float(map_resolution)
        self.age_scale = float(age_scale)
        self.record_trace = bool(record_trace)
        if replan not in REPLAN_MODES:
            raise ValueError(f"replan must be one of {REPLAN_MODES}, got {replan!r}")
        self.replan = replan
        if invalid_action not in INVALID_ACTION_MODES:
            raise ValueError(
                f"invalid_action must be one of {INVALID_ACTION_MODES}, got {invalid_action!r}"
            )
        self.invalid_action = invalid_action
        if not (math.isfinite(invalid_action_penalty) and invalid_action_penalty >= 0):
            raise ValueError(
                "invalid_action_penalty must be a finite number >= 0, got "
                f"{invalid_action_penalty!r}"
            )
        self.invalid_action_penalty = float(invalid_action_penalty)
        self.max_map_landmarks = int(max_map_landmarks)
        self.render_mode = render_mode

        k = self.n_slots
        pose_space = self._env.observation_space["est_pose"]
        span = float(np.hypot(*(pose_space.high[:2] - pose_space.low[:2])))
        self._span = span
        far = 4.0 * span  # a planned path is longer than the straight line
        f_lo = np.tile(
            np.array([-span, -span, 0.0, -np.pi, 0.0, 0.0, 0.0, 0.0], np.float32), (k, 1)
        )
        f_hi = np.tile(np.array([span, span, span, np.pi, 1.0, 1.0, far, 1.0], np.float32), (k, 1))
        s_hi = np.ones(len(MAP_SUMMARY), dtype=np.float32)
        s_hi[1] = 4.0
        self.observation_space = spaces.Dict(
            {
                "frontiers": spaces.Box(f_lo, f_hi, dtype=np.float32),
                "frontier_mask": spaces.Box(0, 1, shape=(k,), dtype=np.int8),
                "est_pose": spaces.Box(pose_space.low, pose_space.high, dtype=np.float32),
                "coverage": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
                "map_summary": spaces.Box(np.zeros_like(s_hi), s_hi, dtype=np.float32),
                "budget_used": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
            }
        )
        self.action_space = MaskedDiscrete(k)
        self.action_space.attach(self)

        self.core = ExplorerCore(
            self.explore_params, rechoose="update" if replan == "update" else "event"
        )
        self._pending: Generator[GoalChoice, int, ExploreCommand] | None = None
        self._choice: GoalChoice | None = None  # the decision the agent is asked
        self._mask: NDArray[np.int8] | None = None
        self._slots = np.zeros((0, 2))
        self._low_obs: dict[str, Any] | None = None
        self._low_info: dict[str, Any] = {}
        self._grid: CoverageGrid | None = None
        self._grid_scans: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
        self._total_steps = 0
        self._macro_steps = 0
        self._done = False
        self._goal: NDArray[np.float64] | None = None
        self._gain_offsets = _disc_offsets(self.gain_radius, self.map_resolution)
        self._sector_offsets = _disc_offsets(2.0 * self.max_range, self.map_resolution)
        self._sector_angles = np.arctan2(self._sector_offsets[:, 1], self._sector_offsets[:, 0])
        self._env.unwrapped.add_overlay_source(self)

    # ------------------------------------------------------------------ properties
    @property
    def frontier_map(self) -> FrontierMap:
        """The controller's frontier set (``Frontier temp`` of Section 4)."""
        return self.core.frontier_map

    @property
    def planner(self) -> GridPlanner | None:
        """The controller's grid planner (None without ``use_planner``)."""
        return self.core.planner if self.explore_params.use_planner else None

    @property
    def explore_env(self) -> gym.Env:
        """The composed ``ACSLAMExplore-v0`` env (sensor env + SLAM observation layer)."""
        return self._env

    @property
    def map_spec(self) -> MapSpec:
        """The current world's map."""
        return self._env.unwrapped.map_spec

    @property
    def slam(self):
        """The running SLAM filter."""
        return self._env.slam

    @property
    def total_control_steps(self) -> int:
        """Control steps (0.1 s each) since the last reset."""
        return self._total_steps

    @property
    def slot_frontiers(self) -> NDArray[np.float64]:
        """(n, 2) world positions of the frontiers in the valid slots, slot order (a copy)."""
        return self._slots.copy()

    def action_masks(self) -> NDArray[np.bool_]:
        """(K,) bool: True for the slots that hold a kept frontier (sb3-contrib's hook)."""
        if self._mask is None:
            raise RuntimeError("action_masks() called before reset()")
        return self._mask.astype(bool)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs_low, info_low = self._env.reset(seed=seed, options=options)
        self.core.reset()
        self._pending, self._choice = None, None
        self._grid_scans = []
        self._grid = CoverageGrid(
            _estimate_spec(self.map_spec),
            self.beam_angles,
            self.max_range,
            self.map_resolution,
        )
        self._total_steps = 0
        self._macro_steps = 0
        self._done = False
        self._goal = None
        trace = _Trace(self.record_trace)
        start_path = float(info_low["path_length"])
        self._ingest(obs_low, info_low)
        trace.add(info_low)  # at reset the trace starts with the first scan's state
        # the controller's start (look-around turn) until it asks for the first goal
        steps = 0
        result = self._advance(
            self.core.begin(*self._core_inputs(obs_low), **self._kw(obs_low))
        )
        while result is not None:
            if result.done:
                raise RuntimeError(
                    f"no frontier at the start of map {self.map_spec.name!r} at pose "
                    f"{np.round(self._low_info['true_pose'], 3).tolist()}"
                )
            obs_low, _r, _term, _trunc, info_low = self._env.step(self._action(result))
            steps += 1
            self._total_steps += 1
            self._ingest(obs_low, info_low)
            trace.add(info_low)
            result = self._advance(
                self.core.begin(*self._core_inputs(obs_low), **self._kw(obs_low))
            )
        obs = self._observe()
        info = self._info(
            outcome="reset",
            control_steps=steps,
            distance_m=float(self._low_info["path_length"]) - start_path,
            new_area_m2=0.0,
            trace=trace,
        )
        return obs, info

    def step(self, action):
        if self._mask is None:
            raise ResetNeeded(f"{type(self).__name__}.step() called before reset(): "
                              "call env.reset() first")
        requested = self._validate_action(action)
        slot = self._valid_slot(requested)
        goal = self._slots[slot].copy()
        self._goal = goal
        trace = _Trace(self.record_trace)
        start_path = float(self._low_info["path_length"])
        reward_env = 0.0
        new_area = 0.0
        steps = 0
        outcome = ""
        terminated = truncated = False
        pending, self._pending = self._pending, None
        result = self._advance(pending, send=slot)
        while True:
            if result is None:  # the controller asks for a goal again
                outcome = _OUTCOME_OF_REASON.get(self._choice.reason, self._choice.reason)
                break
            if result.done:
                outcome = self._last_reason()
                terminated = True
                self._done = True
                break
            if self._total_steps >= self.max_control_steps:
                outcome = "time_limit"
                truncated = True
                break
            obs_low, r, term, trunc, info_low = self._env.step(self._action(result))
            steps += 1
            self._total_steps += 1
            reward_env += float(r)
            new_area += float(info_low["new_area_m2"])
            self._ingest(obs_low, info_low)
            trace.add(info_low)
            if term:
                outcome = "coverage"
                terminated = True
                break
            if trunc:  # pragma: no cover - the composed env has no time limit of its own
                outcome = "time_limit"
                truncated = True
                break
            if steps >= self.macro_step_budget:
                self.core.request_choice()
            result = self._advance(
                self.core.begin(*self._core_inputs(obs_low), **self._kw(obs_low))
            )
        self._macro_steps += 1
        if self.max_steps is not None and self._macro_steps >= self.max_steps:
            truncated = True
        distance = float(self._low_info["path_length"]) - start_path
        self._goal = None
        if self._pending is None:  # episode over: the slots as they stand
            self._choice = None if self._done else self.core.candidates()
        obs = self._observe()
        info = self._info(
            outcome=outcome,
            control_steps=steps,
            distance_m=distance,
            new_area_m2=new_area,
            trace=trace,
        )
        info["goal"] = goal
        info["slot"] = slot
        info["requested_slot"] = requested
        info["invalid_action"] = requested != slot
        reward = reward_env - self.distance_cost * distance
        if requested != slot:
            reward -= self.invalid_action_penalty
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()
        super().close()

    # ------------------------------------------------------------------ internals
    def _validate_action(self, action) -> int:
        try:
            a = np.asarray(action)
        except (TypeError, ValueError) as exc:  # pragma: no cover - asarray accepts nearly all
            raise ValueError(f"action must be an integer slot, got {action!r}") from exc
        if a.size != 1 or not (
            np.issubdtype(a.dtype, np.integer)
            or (np.issubdtype(a.dtype, np.floating) and np.isfinite(a).all() and a == np.round(a))
        ):
            raise ValueError(
                f"action must be one integer slot in 0..{self.n_slots - 1}, got {action!r}"
            )
        slot = int(a.reshape(-1)[0])
        if not 0 <= slot < self.n_slots:
            raise ValueError(f"action {slot} is outside the slots 0..{self.n_slots - 1}")
        return slot

    def _valid_slot(self, slot: int) -> int:
        """The slot executed for ``slot`` under ``invalid_action`` (itself if valid)."""
        if self._mask[slot]:
            return slot
        valid = np.flatnonzero(self._mask)
        if self.invalid_action == "raise":
            raise ValueError(
                f"action {slot} chooses a masked slot: only slots {valid.tolist()} hold a "
                "frontier (use action_masks() or info['action_mask'], or "
                "invalid_action='first')"
            )
        # the valid slots are 0..n-1 (the mask is never all False while an action is due)
        if self.invalid_action == "wrap":
            return int(valid[slot % valid.size])
        return int(valid[0])

    def _est_pose(self) -> NDArray[np.float64]:
        # the observation's (float32) estimate, exactly what FrontierExplorer reads
        return np.asarray(self._low_obs["est_pose"], dtype=np.float64)

    def _core_inputs(self, obs_low: dict[str, Any]) -> tuple:
        """The controller's inputs from one observation, as FrontierExplorer passes them."""
        return (
            np.asarray(obs_low["est_pose"], dtype=np.float64),
            np.asarray(obs_low["est_landmarks"], dtype=np.float64),
            np.asarray(obs_low["scan"], dtype=np.float64),
            self.beam_angles,
            self.max_range,
        )

    @staticmethod
    def _kw(obs_low: dict[str, Any]) -> dict[str, Any]:
        return {"landmarks_mask": np.asarray(obs_low["est_landmarks_mask"]).astype(bool)}

    def _advance(
        self, gen: Generator[GoalChoice, int, ExploreCommand], send: int | None = None
    ) -> ExploreCommand | None:
        """Run the controller's step to its next goal decision (kept pending, returns None)
        or to its command (returned)."""
        try:
            choice = next(gen) if send is None else gen.send(send)
        except StopIteration as stop:
            return stop.value
        self._pending, self._choice = gen, choice
        return None

    def _last_reason(self) -> str:
        """The outcome of a macro step that ended the exploration (no frontier left)."""
        st = self.core.state
        if st is not None and EVENT_REACHED in st.events:
            return "reached"
        return "gave_up" if st is not None and EVENT_GAVE_UP in st.events else "covered"

    def _ingest(self, obs_low: dict[str, Any], info_low: dict[str, Any]) -> None:
        """Take in one control step's observation; the estimated map's update waits for
        the next observation (only observations read it)."""
        self._low_obs, self._low_info = obs_low, info_low
        pose = self._est_pose()
        self._grid_scans.append((pose, validate_ranges(obs_low["scan"], self.max_range)))

    def _action(self, cmd: ExploreCommand) -> NDArray[np.float32]:
        """Section 5's command ``(v, omega)`` normalised to the env's action in [-1, 1]."""
        rp = self.robot_params
        # np.clip to [-1, 1] of two finite floats, then float32
        return np.array(
            [
                min(max(cmd.v / rp.v_max, -1.0), 1.0),
                min(max(cmd.omega / rp.omega_max, -1.0), 1.0),
            ],
            dtype=np.float32,
        )

    def _gains(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Share of the gain disc around each point that the estimated map has not seen."""
        if points.shape[0] == 0:
            return np.zeros(0)
        res = self.map_resolution
        grid = self._grid
        ny, nx = grid.shape
        off = self._gain_offsets
        ix = np.floor(points[:, 0] / res).astype(np.int64)[:, None] + off[None, :, 0]
        iy = np.floor(points[:, 1] / res).astype(np.int64)[:, None] + off[None, :, 1]
        inside = (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
        unseen = np.zeros(ix.shape, dtype=bool)
        unseen[inside] = ~grid.seen[iy[inside], ix[inside]]
        area = math.pi * self.gain_radius**2
        return np.minimum(unseen.sum(axis=1) * res * res / area, 1.0)

    def _sectors(self, pose: NDArray[np.float64]) -> NDArray[np.float64]:
        res = self.map_resolution
        grid = self._grid
        ny, nx = grid.shape
        off = self._sector_offsets
        ix = int(math.floor(pose[0] / res)) + off[:, 0]
        iy = int(math.floor(pose[1] / res)) + off[:, 1]
        inside = (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
        rel = np.mod(self._sector_angles[inside] - pose[2] + np.pi, 2 * np.pi)
        sector = np.minimum((rel / (2 * np.pi / N_SECTORS)).astype(np.int64), N_SECTORS - 1)
        unseen = ~grid.seen[iy[inside], ix[inside]]
        total = np.bincount(sector, minlength=N_SECTORS)
        miss = np.bincount(sector, weights=unseen, minlength=N_SECTORS)
        return np.where(total > 0, miss / np.maximum(total, 1), 0.0)

    def _flush_grid(self) -> None:
        """Mark the scans taken since the last observation on the estimated map."""
        if self._grid_scans:
            poses, ranges = zip(*self._grid_scans, strict=True)
            self._grid.update_many(np.stack(poses), np.stack(ranges))
            self._grid_scans = []

    def _observe(self) -> dict[str, NDArray]:
        self._flush_grid()
        k = self.n_slots
        fm = self.frontier_map
        pose = self._est_pose()
        choice = self._choice
        m = 0 if choice is None else min(len(choice), k)
        pts = np.zeros((0, 2)) if choice is None else choice.frontiers[:m]
        feats = np.zeros((k, len(FRONTIER_FEATURES)), dtype=np.float64)
        if m:
            # the features are measured from this observation's pose
            delta = pts - pose[:2]
            d = np.hypot(delta[:, 0], delta[:, 1])
            b = wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - pose[2])
            reachable = choice.reachable[:m]
            pd = choice.path_distances[:m]
            feats[:m, 0] = d * np.cos(b)
            feats[:m, 1] = d * np.sin(b)
            feats[:m, 2] = d
            feats[:m, 3] = b
            feats[:m, 4] = np.minimum(choice.ages[:m] / self.age_scale, 1.0)
            feats[:m, 5] = self._gains(pts)
            feats[:m, 6] = np.where(reachable, np.nan_to_num(pd, nan=0.0, posinf=0.0), d)
            feats[:m, 7] = reachable
        space = self.observation_space
        feats = np.clip(feats, space["frontiers"].low, space["frontiers"].high)
        mask = np.zeros(k, dtype=np.int8)
        mask[:m] = 1
        self._mask = mask
        self._slots = pts
        grid = self._grid
        summary = np.zeros(len(MAP_SUMMARY), dtype=np.float64)
        summary[0] = grid.fraction
        summary[1] = min(len(fm) / k, 4.0)
        summary[2] = min(self._low_info["n_est_landmarks"] / self.max_map_landmarks, 1.0)
        summary[3:] = self._sectors(pose)
        ps = space["est_pose"]
        return {
            "frontiers": feats.astype(np.float32),
            "frontier_mask": mask.copy(),
            "est_pose": np.clip(pose, ps.low, ps.high).astype(np.float32),
            "coverage": np.array([self._low_info["coverage"]], dtype=np.float32),
            "map_summary": np.clip(summary, 0.0, space["map_summary"].high).astype(np.float32),
            "budget_used": np.array(
                [min(self._total_steps / self.max_control_steps, 1.0)], dtype=np.float32
            ),
        }

    def _info(
        self,
        *,
        outcome: str,
        control_steps: int,
        distance_m: float,
        new_area_m2: float,
        trace: _Trace,
    ) -> dict[str, Any]:
        li = self._low_info
        info: dict[str, Any] = {
            "action_mask": self._mask.copy(),
            "n_frontiers": len(self.frontier_map),
            "outcome": outcome,
            "control_steps": int(control_steps),
            "total_control_steps": int(self._total_steps),
            "distance_m": float(distance_m),
            "new_area_m2": float(new_area_m2),
            "coverage": float(li["coverage"]),
            "path_length": float(li["path_length"]),
            "collisions": int(li["collisions"]),
            "sim_time": float(li["sim_time"]),
            "true_pose": np.asarray(li["true_pose"], dtype=np.float64).copy(),
            "est_pose": self._est_pose().copy(),
            "pose_error_m": float(li["pose_error_m"]),
            "no_frontier": bool(self._done),
        }
        if self.record_trace:
            info["trace"] = trace.as_dict()
        return info

    def render_overlay(self) -> Overlay | None:
        """This env's layers (:mod:`acslam_gym.render`): the kept frontiers, the numbered
        slots of the last observation and the goal being pursued."""
        if self._mask is None:
            return None
        return Overlay(
            frontiers=self.frontier_map.frontiers,
            slots=self._slots,
            goal=None if self._goal is None else self._goal.copy(),
            status={"frontiers": str(len(self.frontier_map)),
                    "control steps": str(self._total_steps)},
        )

    def add_overlay_source(self, source: OverlaySource) -> None:
        """Draw ``source.render_overlay()`` in every frame (see :mod:`acslam_gym.render`)."""
        self._env.unwrapped.add_overlay_source(source)

    def remove_overlay_source(self, source: OverlaySource) -> None:
        """Stop drawing ``source`` (no error if it was not attached)."""
        self._env.unwrapped.remove_overlay_source(source)


class _Trace:
    """Per-control-step coverage, path length, collisions and true pose
    (``record_trace``)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.coverage: list[float] = []
        self.path: list[float] = []
        self.collisions: list[int] = []
        self.poses: list[NDArray] = []

    def add(self, info: dict[str, Any]) -> None:
        if self.enabled:
            self.coverage.append(float(info["coverage"]))
            self.path.append(float(info["path_length"]))
            self.collisions.append(int(info["collisions"]))
            self.poses.append(np.asarray(info["true_pose"], dtype=np.float64))

    def as_dict(self) -> dict[str, NDArray]:
        return {
            "coverage": np.asarray(self.coverage, dtype=np.float64),
            "path_length": np.asarray(self.path, dtype=np.float64),
            "collisions": np.asarray(self.collisions, dtype=np.int64),
            "true_pose": np.asarray(self.poses, dtype=np.float64).reshape(-1, 3),
        }


def _disc_offsets(radius: float, res: float) -> NDArray[np.int64]:
    """Integer cell offsets (N, 2) whose centres lie within ``radius`` of a cell centre."""
    k = int(math.ceil(radius / res))
    oy, ox = np.mgrid[-k : k + 1, -k : k + 1]
    keep = np.hypot(ox, oy) * res <= radius
    return np.column_stack([ox[keep], oy[keep]]).astype(np.int64)


def _check_int(value: Any, name: str, minimum: int) -> None:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _sensor_env(env: gym.Env) -> gym.Env:
    """The raw ``ACSLAMSensors-v0`` env inside ``env`` (also inside the frontier env)."""
    u = env.unwrapped
    return u.explore_env.unwrapped if isinstance(u, ACSLAMFrontierChoiceEnv) else u


class ProceduralMapSeeds(gym.Wrapper):
    """Draw the procedural map of every reset from a fixed seed range ``[low, high)``.

    For training and evaluation on disjoint sets of worlds (:data:`TRAIN_MAP_SEEDS`,
    :data:`VALIDATION_MAP_SEEDS`, :data:`TEST_MAP_SEEDS`). Works with every env id built
    with ``map="procedural"``. ``mode="random"``: seeds drawn uniformly with a Generator
    seeded from the ``seed`` of ``reset`` (or, before the first seeded reset, from the
    env's ``np_random``); ``mode="cycle"``: ``low, low + 1, ...`` in turn (fixed
    evaluation sets). An explicit ``options["map_seed"]`` wins. The seed used is
    ``info["map_seed"]``.
    """

    def __init__(self, env: gym.Env, low: int, high: int, mode: str = "random") -> None:
        super().__init__(env)
        if int(low) != low or int(high) != high or not 0 <= low < high:
            raise ValueError(f"need integers 0 <= low < high, got low={low!r}, high={high!r}")
        if mode not in ("random", "cycle"):
            raise ValueError(f"mode must be 'random' or 'cycle', got {mode!r}")
        if _sensor_env(env).map_name != "procedural":
            raise ValueError(
                "ProceduralMapSeeds needs an env built with map='procedural', got map "
                f"{_sensor_env(env).map_name!r}"
            )
        self.low, self.high, self.mode = int(low), int(high), mode
        self._rng: np.random.Generator | None = None
        self._next = self.low

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        if "map_seed" not in options:
            if self.mode == "cycle":
                options["map_seed"] = self._next
                self._next = self.low + (self._next + 1 - self.low) % (self.high - self.low)
            else:
                if seed is not None:
                    self._rng = np.random.default_rng([int(seed), 0x5EED])
                elif self._rng is None:
                    self._rng = np.random.default_rng(
                        int(self.env.unwrapped.np_random.integers(2**63 - 1))
                    )
                options["map_seed"] = int(self._rng.integers(self.low, self.high))
        obs, info = self.env.reset(seed=seed, options=options)
        info = dict(info)
        info["map_seed"] = int(options["map_seed"])
        return obs, info
