"""``ACSLAMSensors-v0``: the simulated robot's raw sensors, without SLAM."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded

from acslam_gym.maps import DEFAULT_MAP, MapError, MapSpec, get_map
from acslam_gym.render import (
    Overlay,
    OverlaySource,
    OverlaySources,
    SceneRenderer,
    default_render_size,
    validate_render_size,
)
from acslam_gym.sensing import SensorStep, fill_sensor_observation
from acslam_gym.world import World, WorldConfig

from .spaces import (
    MAX_ODOMETRY_STEP,
    action_space,
    sensor_observation_space,
    validate_action,
    validate_max_steps,
)

NOISE_PRESETS = ("paper", "none")


class ACSLAMSensorsEnv(gym.Env):
    """``ACSLAMSensors-v0``: the simulated robot's raw sensors, without SLAM.

    ## Description
    A differential-drive robot (Pioneer 3-DX defaults) in a 2-D world of walls and circular
    landmarks, simulated with pymunk, carrying the paper's 180-degree laser range finder
    (181 beams, 1.10 m). The agent drives the robot to see as much of the free space as it
    can. This is the raw sensor env: it reports odometry and landmark observations but no
    pose estimate. ``ACSLAMExplore-v0`` (:class:`~acslam_gym.envs.explore.ACSLAMExploreEnv`)
    runs a SLAM filter (ACSLAM by default) on it.

    What a step yields is also published as ``env.unwrapped.sensor_step``, a
    :class:`acslam_gym.sensing.SensorStep` (odometry increment, landmark observations with
    their true ids, scan and true pose, float64): the observation is filled from it, and the
    SLAM layer reads it.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: normalised ``(v, omega)``; ``v = a[0] * v_max``
    (0.4 m/s) and ``omega = a[1] * omega_max`` (1.5 rad/s). Values outside [-1, 1] are
    clipped (documented); NaN, inf or a wrong shape raise ``ValueError``.

    ## Observation Space
    A ``Dict`` of finite ``Box`` es:

    | key | shape | meaning |
    |-----|-------|---------|
    | ``scan`` | (B,) | laser ranges (m), ``max_range`` where nothing was hit |
    | ``odometry`` | (3,) | encoder increment (dx, dy, dtheta) in the previous robot frame |
    | ``landmarks`` | (L, 2) | extracted landmark (range m, bearing rad), zero-padded |
    | ``landmark_mask`` | (L,) int8 | 1 where the row of ``landmarks`` is an observation |

    If more than ``L = max_landmarks`` landmarks are extracted, the nearest ``L`` are kept
    (``info["landmarks_dropped"]`` counts the rest).

    ## Rewards
    Newly seen free area (m^2) of the ground-truth coverage grid, minus
    ``collision_penalty`` for each new contact with an obstacle.

    ## Starting State
    The map's start pose (or ``options["start_pose"]``). With ``map="procedural"`` a new
    world is generated on every reset from the env's ``np_random`` (or from
    ``options["map_seed"]``).

    ## Episode End
    ``terminated`` when the coverage reaches ``coverage_threshold``; ``truncated`` after
    ``max_steps`` steps (default 5000, 500 s simulated), by the env itself: ``gym.make``
    returns this env with no wrapper, so ``help(env)`` shows this card. ``step()`` before
    the first ``reset()`` raises ``gymnasium.error.ResetNeeded``.

    ## Info
    ``true_pose`` (x, y, theta), ``coverage`` in [0, 1], ``collisions`` (count),
    ``in_contact``, ``landmark_ids`` (true map index of each extraction, -1 if none),
    ``landmark_obs`` (n, 2) float64, ``odometry`` float64, ``new_area_m2``, ``sim_time``,
    ``path_length``, ``landmarks_dropped``.

    ## Arguments
    ``gym.make("ACSLAMSensors-v0", map="case1", noise="paper", max_landmarks=16,
    coverage_threshold=0.99, collision_penalty=0.5, world_config=None, render_mode=None,
    render_size=None, laser_range=None, max_steps=5000)``

    * ``map``: a preset name (``case1``, ``sparse``, ``compressed``, ``small_room``,
      ``empty_room``), ``"procedural"``, a path to a ``.png`` / ROS ``.yaml`` file, or a
      ``MapSpec``.
    * ``noise``: ``"paper"`` (variance 1e-5 m^2 on ranges and odometry) or ``"none"``
      (Case II); ignored when ``world_config`` is given.
    * ``world_config``: a full ``acslam_gym.world.WorldConfig``.
    * ``render_mode``: ``"rgb_array"`` (``render()`` returns an (H, W, 3) uint8 frame) or
      ``"human"`` (a window, updated every step, ``render_fps`` frames/s).
    * ``render_size``: ``(W, H)`` frame size in pixels. Default: taken once from the map the
      env is built with (120 px/m plus the status / legend panel, at most 1280 x 800) and
      kept for every later map, so procedural resets give frames of one size.
    * ``laser_range``: LRF range (m) replacing ``world_config.lidar.max_range``, e.g. 20.0
      for the LMS100's real range on building-scale floor plans (default: the paper's
      1.10 m). ``FrontierExplorer.for_env`` adapts the explorer to it.
    * ``max_steps``: the step limit of an episode (``truncated`` at it), None for none.
      ``gym.make(id, max_episode_steps=N)`` works as well: Gymnasium then puts its
      ``TimeLimit(N)`` around the env (``help(env.unwrapped)`` is this card), which can
      shorten an episode but not lengthen it past ``max_steps``.

    ## Rendering
    A frame shows the map (unseen space shaded), the robot, its scan and path, and the
    overlay layers of :mod:`acslam_gym.render` (the SLAM layer's particles, estimate and
    landmark ellipses, a policy's frontiers, goal and path), with a status line and a
    legend. A policy adds its layers with ``acslam_gym.render.attach_overlay(env, policy)``.

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        map: str | MapSpec = DEFAULT_MAP,
        noise: str = "paper",
        max_landmarks: int = 16,
        coverage_threshold: float = 0.99,
        collision_penalty: float = 0.5,
        world_config: WorldConfig | None = None,
        render_mode: str | None = None,
        render_size: tuple[int, int] | None = None,
        laser_range: float | None = None,
        max_steps: int | None = 5000,
    ) -> None:
        self.max_steps = validate_max_steps(max_steps)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        if noise not in NOISE_PRESETS:
            raise ValueError(f"noise must be one of {NOISE_PRESETS}, got {noise!r}")
        if int(max_landmarks) != max_landmarks or max_landmarks < 1:
            raise ValueError(f"max_landmarks must be an integer >= 1, got {max_landmarks!r}")
        if not (0.0 < coverage_threshold <= 1.0):
            raise ValueError(f"coverage_threshold must be in (0, 1], got {coverage_threshold!r}")
        if not (np.isfinite(collision_penalty) and collision_penalty >= 0):
            raise ValueError(f"collision_penalty must be >= 0, got {collision_penalty!r}")
        if world_config is None:
            world_config = WorldConfig.noiseless() if noise == "none" else WorldConfig()
        if laser_range is not None:
            if not (np.isfinite(laser_range) and laser_range > 0):
                raise ValueError(f"laser_range must be > 0 m, got {laser_range!r}")
            world_config = replace(
                world_config, lidar=replace(world_config.lidar, max_range=float(laser_range))
            )
        self.world_config = world_config
        self.map_name = map
        self._procedural = isinstance(map, str) and map == "procedural"
        self.map_spec: MapSpec = get_map("procedural", seed=0) if self._procedural else get_map(map)
        self.max_landmarks = int(max_landmarks)
        self.coverage_threshold = float(coverage_threshold)
        self.collision_penalty = float(collision_penalty)
        self.render_mode = render_mode
        self.render_size = validate_render_size(render_size) or default_render_size(
            self.map_spec)
        lp = world_config.lidar
        self.beam_angles = lp.angles
        self.max_range = float(lp.max_range)
        self.action_space = action_space()
        self.observation_space = sensor_observation_space(
            lp.n_beams, lp.max_range, self.max_landmarks
        )
        self.world = World(self.map_spec, world_config)
        #: What is drawn over the scene: the env's layers and attached policies
        #: (:func:`acslam_gym.render.attach_overlay`).
        self.overlay_sources = OverlaySources()
        #: Set by a layer above (the SLAM wrapper) that finishes a step after this env and
        #: shows the ``"human"`` frame itself then (so the frame shows its updated state).
        self.human_frames_by_wrapper = False
        self._steps = 0
        self._needs_reset = True
        self._renderer: SceneRenderer | None = None
        self._window = None
        self._clock = None
        self._true_path: list[np.ndarray] = []
        self._max_landmark_range = float(self.observation_space["landmarks"].high[0, 0])
        #: The last step's sensor output (see the card); None before the first reset.
        self.sensor_step: SensorStep | None = None

    # ----------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"start_pose", "map_seed"}
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; expected 'start_pose', 'map_seed'"
            )
        if self._procedural:
            map_seed = options.get("map_seed")
            if map_seed is None:
                map_seed = int(self.np_random.integers(2**31 - 1))
            elif int(map_seed) != map_seed or map_seed < 0:
                raise ValueError(f"map_seed must be a non-negative integer, got {map_seed!r}")
            self._set_spec(get_map("procedural", seed=int(map_seed)))
        elif "map_seed" in options:
            raise ValueError(f"map_seed is only valid with map='procedural', not {self.map_name!r}")
        start = options.get("start_pose")
        if start is not None:
            start = np.asarray(start, dtype=np.float64)
        self.world.reset(start)
        self._true_path = [self.world.pose[:2].copy()]
        self._steps = 0
        self._needs_reset = False
        obs, info = self._observe(np.zeros(3))
        self._render_frame_if_human()
        return obs, info

    def step(self, action):
        if self._needs_reset:
            raise ResetNeeded(f"{type(self).__name__}.step() called before reset(): "
                              "call env.reset() first")
        a = validate_action(action)
        rp = self.world_config.robot
        # out-of-range actions are clipped to [-1, 1]
        v = min(max(float(a[0]), -1.0), 1.0) * rp.v_max
        omega = min(max(float(a[1]), -1.0), 1.0) * rp.omega_max
        collisions_before = self.world.collisions
        odo = self.world.step(v, omega, self.np_random)
        obs, info = self._observe(odo)
        new_collision = self.world.collisions > collisions_before
        reward = info["new_area_m2"] - self.collision_penalty * float(new_collision)
        terminated = info["coverage"] >= self.coverage_threshold
        self._steps += 1
        truncated = self.max_steps is not None and self._steps >= self.max_steps
        if self.render_mode is not None:  # the drawn path
            self._true_path.append(info["true_pose"][:2].copy())
            self._render_frame_if_human()
        return obs, float(reward), bool(terminated), truncated, info

    # ----------------------------------------------------------------- internals
    def _set_spec(self, spec: MapSpec) -> None:
        self.map_spec = spec
        self.world = World(spec, self.world_config)
        self._renderer = None

    def _observe(self, odo: np.ndarray):
        world = self.world
        if abs(odo[0]) > MAX_ODOMETRY_STEP or abs(odo[1]) > MAX_ODOMETRY_STEP:
            raise RuntimeError(
                f"odometry increment {odo.tolist()} exceeds the 1 m observation bound"
            )
        step = world.sense(self.np_random, odo).nearest(self.max_landmarks)
        self.sensor_step = step
        new = world.coverage.update(step.true_pose, step.scan)
        obs = fill_sensor_observation(step, self.max_landmarks, self._max_landmark_range)
        cov = world.coverage
        info = {
            "true_pose": step.true_pose,
            "coverage": cov.fraction,
            "collisions": world.collisions,
            "in_contact": world.in_contact,
            "landmark_ids": step.landmark_ids,
            "landmark_obs": step.landmarks,
            "odometry": odo,
            "new_area_m2": new * cov.resolution**2,
            "sim_time": world.time,
            "path_length": world.path_length,
            "landmarks_dropped": step.landmarks_dropped,
        }
        return obs, info

    # ----------------------------------------------------------------- rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        surf = self._draw()
        if self.render_mode == "rgb_array":
            return self._renderer.to_array()
        self._show(surf)
        return None

    def add_overlay_source(self, source: OverlaySource) -> None:
        """Draw ``source.render_overlay()`` in every frame (see :mod:`acslam_gym.render`)."""
        self.overlay_sources.add(source)

    def remove_overlay_source(self, source: OverlaySource) -> None:
        """Stop drawing ``source`` (no error if it was not attached)."""
        self.overlay_sources.remove(source)

    def render_overlay(self) -> Overlay:
        """This env's own layer: the status entries (step, simulated time, coverage)."""
        return Overlay(status={
            "step": str(self._steps),
            "t": f"{self.world.time:.1f} s",
            "coverage": f"{100.0 * self.world.coverage.fraction:.1f} %",
            "collisions": str(self.world.collisions),
        })

    def _draw(self):
        if self._renderer is None:
            self._renderer = SceneRenderer(self.map_spec, size=self.render_size)
        cov = self.world.coverage
        return self._renderer.draw(
            self.world.pose,
            scan=self._last_scan(),
            beam_angles=self.beam_angles,
            robot_radius=self.world_config.robot.radius,
            true_path=np.asarray(self._true_path),
            seen=cov.seen & cov.reachable,
            seen_resolution=cov.resolution,
            overlay=self.overlay_sources.collect(self.render_overlay()),
        )

    def _last_scan(self) -> np.ndarray:
        if self.sensor_step is None:
            return np.full(self.beam_angles.shape[0], self.max_range)
        return self.sensor_step.scan

    def _show(self, surf) -> None:
        pg = self._renderer.pygame
        if self._window is None:
            pg.display.init()
            pg.display.set_caption("acslam-gym")
            self._window = pg.display.set_mode(self._renderer.size)
            self._clock = pg.time.Clock()
        pg.event.pump()
        self._window.blit(surf, (0, 0))
        pg.display.flip()
        self._clock.tick(self.metadata["render_fps"])

    def _render_frame_if_human(self) -> None:
        if self.render_mode == "human" and not self.human_frames_by_wrapper:
            self._show(self._draw())

    def close(self) -> None:
        if self._window is not None:
            pg = self._renderer.pygame
            pg.display.quit()
            self._window = None
        super().close()


def _check_map(map_arg) -> None:  # pragma: no cover - used by tooling
    if not isinstance(map_arg, str | MapSpec):
        raise MapError(f"map must be a name, a path or a MapSpec, got {map_arg!r}")
