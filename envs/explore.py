"""``ACSLAMExplore-v0``: the simulated robot's sensors and a SLAM filter, as one env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.error import ResetNeeded

from acslam_gym.slam import SLAMParams

from .sensors_env import ACSLAMSensorsEnv
from .slam_wrapper import SLAMLayer


def _forward(name: str, doc: str) -> property:
    return property(lambda self: getattr(self.sensors, name), doc=doc)


class ACSLAMExploreEnv(gym.Env):
    """``ACSLAMExplore-v0``: the simulated robot's sensors and a SLAM filter, as one env.

    ## Description
    The robot of ``ACSLAMSensors-v0`` (a differential-drive robot with the paper's 180-degree
    laser range finder in a 2-D world of walls and circular landmarks, simulated with pymunk)
    seen through a FastSLAM-family filter, ACSLAM by default: every step the filter consumes
    the step's odometry increment and landmark observations (the sensor env's
    :class:`acslam_gym.sensing.SensorStep`), and the observation gains its estimate. An agent
    explores with what the robot knows (the estimate); the truth stays in ``info`` for
    scoring.

    **The sensor env without SLAM** is ``gym.make("ACSLAMSensors-v0")``; inside this env it
    is ``env.unwrapped.sensors`` (an :class:`~acslam_gym.envs.sensors_env.ACSLAMSensorsEnv`,
    which shares this env's random generator), and the running filter is
    ``env.unwrapped.slam``. The world, its map and the renderer's overlay sources are
    reachable here too (``world``, ``world_config``, ``map_spec``, ``beam_angles``,
    ``sensor_step``, ``add_overlay_source`` for :func:`acslam_gym.render.attach_overlay`).
    To put the same SLAM layer on a sensor env of your own, wrap it in
    :class:`~acslam_gym.envs.slam_wrapper.SLAMObservation`.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: normalised ``(v, omega)``; ``v = a[0] * v_max``
    (0.4 m/s) and ``omega = a[1] * omega_max`` (1.5 rad/s), as in ``ACSLAMSensors-v0``.
    Values outside [-1, 1] are clipped; NaN, inf or a wrong shape raise ``ValueError``.

    ## Observation Space
    A ``Dict`` of finite ``Box`` es: the sensor env's keys plus the estimate.

    | key | shape | meaning |
    |-----|-------|---------|
    | ``scan`` | (B,) | laser ranges (m), ``max_range`` where nothing was hit |
    | ``odometry`` | (3,) | encoder increment (dx, dy, dtheta) in the previous robot frame |
    | ``landmarks`` | (L, 2) | extracted landmark (range m, bearing rad), zero-padded |
    | ``landmark_mask`` | (L,) int8 | 1 where the row of ``landmarks`` is an observation |
    | ``est_pose`` | (3,) | estimated pose (x, y, theta) (best particle by default) |
    | ``est_landmarks`` | (K, 2) | the best particle's landmark means, nearest first, padded |
    | ``est_landmarks_mask`` | (K,) int8 | 1 where ``est_landmarks`` holds a landmark |
    | ``n_particles`` | (1,) | the current population size |

    ## Rewards
    Newly seen free area (m^2) of the ground-truth coverage grid, minus
    ``collision_penalty`` for each new contact, as in ``ACSLAMSensors-v0``.

    ## Starting State
    The map's start pose (or ``options["start_pose"]``; ``options["map_seed"]`` with
    ``map="procedural"``); the filter starts there with an empty map and its own Generator
    seeded from the env's ``np_random``.

    ## Episode End
    ``terminated`` at the coverage threshold; ``truncated`` after ``max_steps`` steps
    (default 5000, 500 s simulated), by the env itself: ``gym.make`` returns this env with
    no wrapper, so ``help(env)`` shows this card and ``env.unwrapped is env``. ``step()``
    before the first ``reset()`` raises ``gymnasium.error.ResetNeeded``.

    ## Info
    The sensor env's (``true_pose``, ``coverage``, ``collisions``, ``in_contact``,
    ``landmark_ids``, ``landmark_obs``, ``odometry``, ``new_area_m2``, ``sim_time``,
    ``path_length``, ``landmarks_dropped``) plus ``ess``, ``n_particles``, ``est_pose``,
    ``n_est_landmarks``, ``pose_error_m`` (estimated to true position, m) and ``map_error_m``
    (mean distance from each estimated landmark to the nearest true one, NaN on an empty
    map).

    ## Arguments
    ``gym.make("ACSLAMExplore-v0", filter="acslam", slam_params=None,
    known_correspondence=False, max_map_landmarks=64, estimate="best", max_steps=5000,
    **sensor_kwargs)``

    * ``filter``: ``"acslam"``, ``"fastslam1"``, ``"fastslam2"`` or ``"ceslam"``.
    * ``slam_params``: ``acslam_gym.slam.SLAMParams``; default the paper preset with the
      laser's range and field of view, noise-free when the sensors are.
    * ``known_correspondence``: give the filter the simulator's landmark ids.
    * ``max_map_landmarks``: K, the rows of ``est_landmarks`` (64).
    * ``estimate``: ``"best"`` (the heaviest particle) or ``"mean"`` (weighted mean pose).
    * ``max_steps``: the step limit of an episode, None for none (as ``ACSLAMSensors-v0``;
      ``gym.make(id, max_episode_steps=N)`` adds Gymnasium's ``TimeLimit(N)`` around the
      env, which can shorten an episode but not lengthen it past ``max_steps``).
    * ``**sensor_kwargs``: the sensor env's arguments (``map``, ``noise``,
      ``max_landmarks``, ``coverage_threshold``, ``collision_penalty``, ``world_config``,
      ``render_mode``, ``render_size``), see ``help(acslam_gym.envs.ACSLAMSensorsEnv)``.

    ## Version History
    * v0: initial release.
    """

    metadata = dict(ACSLAMSensorsEnv.metadata)

    def __init__(
        self,
        filter: str = "acslam",
        slam_params: SLAMParams | None = None,
        known_correspondence: bool = False,
        max_map_landmarks: int = 64,
        estimate: str = "best",
        **sensor_kwargs: Any,
    ) -> None:
        #: The raw sensor env this env steps (``ACSLAMSensors-v0`` without its wrappers).
        self.sensors = ACSLAMSensorsEnv(**sensor_kwargs)
        #: The SLAM observation layer (filter, estimate, observation keys).
        self.slam_layer = SLAMLayer(
            self.sensors,
            filter=filter,
            params=slam_params,
            max_map_landmarks=max_map_landmarks,
            known_correspondence=known_correspondence,
            estimate=estimate,
        )
        self.action_space = self.sensors.action_space
        self.observation_space = self.slam_layer.observation_space
        self.render_mode = self.sensors.render_mode

    # the sensor env's random generator is this env's: one stream, as a wrapper would see it
    @property
    def np_random(self):
        """The env's random generator (the sensor env's: one stream for noise and filter)."""
        return self.sensors.np_random

    @np_random.setter
    def np_random(self, value) -> None:
        self.sensors.np_random = value

    @property
    def np_random_seed(self) -> int:
        return self.sensors.np_random_seed

    @property
    def _np_random(self):
        return self.sensors._np_random

    @property
    def slam(self):
        """The running SLAM filter (None before the first reset)."""
        return self.slam_layer.slam

    world = _forward("world", "The simulated :class:`acslam_gym.world.World`.")
    world_config = _forward("world_config", "The world's :class:`~acslam_gym.world.WorldConfig`.")
    map_spec = _forward("map_spec", "The current world's map.")
    map_name = _forward("map_name", "The ``map`` argument.")
    beam_angles = _forward("beam_angles", "Robot-frame beam angles (rad) of the scan.")
    max_range = _forward("max_range", "The laser's range (m).")
    max_steps = _forward("max_steps", "The step limit of an episode (None: no limit).")
    max_landmarks = _forward("max_landmarks", "Rows of the ``landmarks`` observation.")
    sensor_step = _forward("sensor_step", "The last :class:`~acslam_gym.sensing.SensorStep`.")
    overlay_sources = _forward("overlay_sources", "What is drawn over the scene.")
    render_size = _forward("render_size", "The frame size (W, H) in pixels.")
    _renderer = _forward("_renderer", "The sensor env's renderer (it draws this env's frames).")

    def add_overlay_source(self, source) -> None:
        """Draw ``source.render_overlay()`` in every frame (see :mod:`acslam_gym.render`)."""
        self.sensors.add_overlay_source(source)

    def remove_overlay_source(self, source) -> None:
        """Stop drawing ``source`` (no error if it was not attached)."""
        self.sensors.remove_overlay_source(source)

    def render_overlay(self):
        """The sensor env's own layer (status: step, simulated time, coverage)."""
        return self.sensors.render_overlay()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.sensors.reset(seed=seed, options=options)
        return self.slam_layer.reset(obs, info)

    def step(self, action):
        if self.sensors._needs_reset:
            raise ResetNeeded(f"{type(self).__name__}.step() called before reset(): "
                              "call env.reset() first")
        obs, reward, terminated, truncated, info = self.sensors.step(action)
        obs, info = self.slam_layer.step(obs, info)
        return obs, reward, terminated, truncated, info

    def render(self):
        return self.sensors.render()

    def close(self) -> None:
        self.sensors.close()
        super().close()


def make_explore_env(**kwargs: Any) -> ACSLAMExploreEnv:
    """``ACSLAMExploreEnv(**kwargs)``, what ``gym.make("ACSLAMExplore-v0", **kwargs)``
    returns."""
    return ACSLAMExploreEnv(**kwargs)
