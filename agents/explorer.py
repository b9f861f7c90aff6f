"""The paper's autonomous explorer as a policy: frontiers (Section 4) + potential field
(Section 5, Eq. 17-22) on the SLAM estimate of ``ACSLAMExplore-v0``.

:class:`FrontierExplorer` wraps :class:`acslam_gym.explore.ExplorerCore` behind the policy
interface of this package (``reset()``, ``act(observation) -> action``, SB3-style
``predict``), so benchmarks can treat it like a learned policy.

What it reads: only the observation, i.e. what the robot knows:

* ``est_pose`` (3,): the SLAM estimate of the pose (the frontier and field geometry are
  computed in the estimate's frame, docs/paper-reading.md#frontiers);
* ``est_landmarks`` (K, 2) with ``est_landmarks_mask`` (K,): the SLAM map, the obstacles of
  Eq. 19-20;
* ``scan`` (B,): the laser ranges (frontiers of Section 4.1, covered area of Fig. 7, the
  hit-point repulsion extension).

Never the simulator's truth (``info["true_pose"]``, the map). The beam angles, the LRF
range and the robot's limits are configuration, given to the constructor or read from the
env's configuration by :meth:`FrontierExplorer.for_env`.

Extensions switched on by default (see :class:`acslam_gym.explore.ExploreParams`): the grid
planner over the known free space (``use_planner``; the potential field alone stalls
behind posts next to walls and in narrow passages) and, for the paper's short-range laser,
the grid finish (``grid_finish``: when the beam frontiers run out, the unknown pockets on
the planner grid's boundary are visited before exploration ends); a long-range laser
takes its frontiers from the grid boundary and looks around at the start
(``initial_turn``). :func:`run_episode` is the evaluation loop of the scripts: it scores a
policy against the env's ``info`` (ground truth), which the policy never sees.

Usage::

    env = gym.make("ACSLAMExplore-v0", render_mode="rgb_array")
    explorer = FrontierExplorer.for_env(env)
    explorer.attach_overlay(env)        # optional: frontiers, goal, field in render()
                                        # (acslam_gym.render's overlay protocol)
    obs, info = env.reset(seed=0)
    explorer.reset()
    while not explorer.done:
        obs, reward, terminated, truncated, info = env.step(explorer.act(obs))
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from acslam_gym.explore import (
    ExploreCommand,
    ExploreParams,
    ExplorerCore,
    ExploreState,
    GoalSelector,
    explore_params_for,
    explore_params_for_world,
)
from acslam_gym.paths import PathSmoothness, path_smoothness
from acslam_gym.render import Overlay, attach_overlay, detach_overlay

from .policy import Policy

FloatArray = NDArray[np.float64]

#: Observation keys the explorer reads (``est_landmarks_mask`` is optional).
OBSERVATION_KEYS = ("est_pose", "est_landmarks", "scan")


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


class FrontierExplorer(Policy):
    """Frontier exploration driven by the potential field, as a policy object.

    Per call of :meth:`act`: one :meth:`ExplorerCore.step` (frontier update every
    ``step_length``, nearest-frontier goal, Eq. 17-22 field, stall give-up; see
    :mod:`acslam_gym.explore.controller`) on the observation's estimate, and the command
    ``(v, omega)`` (m/s, rad/s) normalised by the robot's limits into the env's action
    ``(v / v_max, omega / omega_max)`` in [-1, 1], float32.

    Args:
        beam_angles: (B,) robot-frame beam angles (rad) of the scan in the observation.
        max_range: LRF range (m); a beam that hits nothing reports it.
        v_max: the robot's forward speed limit (m/s): the action's scale.
        omega_max: the robot's turn-rate limit (rad/s): the action's scale.
        dt: control period (s): turns the stall time into control steps.
        robot_radius: the robot's radius (m), used for ``r_O`` and ``r_W``.
        params: explorer parameters. Default ``ExploreParams.paper(max_range)`` with the
            robot's ``v_max``, ``omega_max``, ``dt`` and ``robot_radius``, and two of its
            extensions on: ``use_planner`` (paths through the known free space, to escape
            the field's local minima) and, for the paper's short-range laser,
            ``grid_finish`` (the grid boundary's pockets once the beam frontiers run out;
            a long-range laser instead looks all round at the start, ``initial_turn = 2
            pi - fov``); :func:`acslam_gym.explore.explore_params_for` lists the rest.
            When given, it is
            used as is except that its ``v_max`` / ``omega_max`` are lowered to the robot's
            limits if larger (a command beyond them would be clipped by the env anyway)
            and ``dt`` / ``robot_radius`` are taken from the arguments.
        field_grid: ``(half_width m, n)`` of the Fig. 18 vector grid published by
            :meth:`attach_overlay`; default ``(0.6, 9)``.
        selector: the goal selector of :class:`ExplorerCore` (a callable
            ``GoalChoice -> index``, :mod:`acslam_gym.explore.selectors`); default the
            nearest frontier (the paper's rule, along the planned path).
        rechoose: when the selector is asked: ``"update"`` (default, the paper: at every
            frontier update and whenever the goal is gone) or ``"event"`` (only when the
            goal is reached, covered or given up).

    Attributes:
        core: the :class:`ExplorerCore` (frontier map, goal, stall counter).
        params: the :class:`ExploreParams` in use.
    """

    def __init__(
        self,
        beam_angles: ArrayLike,
        max_range: float,
        *,
        v_max: float,
        omega_max: float,
        dt: float = 0.1,
        robot_radius: float = 0.25,
        params: ExploreParams | None = None,
        field_grid: tuple[float, int] = (0.6, 9),
        selector: GoalSelector | None = None,
        rechoose: str = "update",
    ) -> None:
        angles = np.asarray(beam_angles, dtype=np.float64)
        if angles.ndim != 1 or angles.size < 2 or not np.all(np.isfinite(angles)):
            raise ValueError(
                f"beam_angles must be a finite (B,) array with B >= 2, got shape {angles.shape}"
            )
        self.beam_angles = angles
        self.max_range = _positive("max_range", max_range)
        self.v_max = _positive("v_max", v_max)
        self.omega_max = _positive("omega_max", omega_max)
        dt = _positive("dt", dt)
        robot_radius = _positive("robot_radius", robot_radius)
        half, n = field_grid
        if not (math.isfinite(half) and half > 0) or int(n) != n or n < 2:
            raise ValueError(
                f"field_grid must be (half_width > 0 m, n >= 2 samples), got {field_grid!r}"
            )
        self.field_grid_spec = (float(half), int(n))
        params = explore_params_for(
            max_range=self.max_range,
            fov=float(angles.max() - angles.min()),
            v_max=self.v_max,
            omega_max=self.omega_max,
            dt=dt,
            robot_radius=robot_radius,
            params=params,
        )
        self.params = params
        self.core = ExplorerCore(params, selector=selector, rechoose=rechoose)
        self._overlay_env: Any = None
        self._overlay_field = True
        self._last: ExploreCommand | None = None
        self._last_pose: FloatArray | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def for_env(
        cls, env: Any, params: ExploreParams | None = None, **kwargs: Any
    ) -> FrontierExplorer:
        """Build the explorer from an env's configuration (never its state).

        Reads ``env.unwrapped.world_config``: the LRF's beam angles and range
        (``lidar``), the robot's ``v_max``, ``omega_max`` and ``radius`` (``robot``) and the
        control period ``dt`` (:func:`acslam_gym.explore.explore_params_for_world`, the
        factory ``ACSLAMFrontierChoice-v0`` uses too). Any env of this package with a
        ``world_config`` works (``ACSLAMExplore-v0`` through its wrappers,
        ``ACSLAMSensors-v0``). ``kwargs`` go to
        the constructor (e.g. ``field_grid``).
        """
        base = getattr(env, "unwrapped", env)
        cfg = getattr(base, "world_config", None)
        if cfg is None:
            raise ValueError(
                f"env {type(base).__name__} has no world_config; build FrontierExplorer "
                "with explicit beam_angles, max_range, v_max and omega_max"
            )
        lp, rp = cfg.lidar, cfg.robot
        return cls(
            lp.angles,
            float(lp.max_range),
            v_max=float(rp.v_max),
            omega_max=float(rp.omega_max),
            dt=float(cfg.dt),
            robot_radius=float(rp.radius),
            params=explore_params_for_world(cfg, params),
            **kwargs,
        )

    # ------------------------------------------------------------------ policy API
    def reset(self) -> None:
        """Start a new exploration (call after ``env.reset``): no frontiers, not done."""
        self.core.reset()
        self._last = None
        self._last_pose = None

    @property
    def done(self) -> bool:
        """True once no frontier is left (exploration finished); latched until reset."""
        return self.core.done

    @property
    def state(self) -> ExploreState | None:
        """The explorer's state after the last :meth:`act` (frontiers, goal, field, events)."""
        return self.core.state

    @property
    def last_command(self) -> ExploreCommand | None:
        """The last command in SI units (``v`` m/s, ``omega`` rad/s), or None."""
        return self._last

    def act(
        self, observation: Mapping[str, Any], deterministic: bool = True
    ) -> NDArray[np.float32]:
        """One control step on an observation of ``ACSLAMExplore-v0`` (the explorer is
        deterministic: ``deterministic`` changes nothing).

        Reads ``est_pose``, ``est_landmarks`` (rows where ``est_landmarks_mask`` is 1; all
        rows if the mask is absent) and ``scan``. Returns the normalised action
        ``(v / v_max, omega / omega_max)``, float32 in [-1, 1]; ``(0, 0)`` once done.
        """
        missing = [k for k in OBSERVATION_KEYS if k not in observation]
        if missing:
            raise ValueError(
                f"observation lacks {missing}; FrontierExplorer needs {list(OBSERVATION_KEYS)} "
                "(the observation of ACSLAMExplore-v0)"
            )
        pose = np.asarray(observation["est_pose"], dtype=np.float64).reshape(-1)
        lms = np.asarray(observation["est_landmarks"], dtype=np.float64)
        mask = observation.get("est_landmarks_mask")
        scan = np.asarray(observation["scan"], dtype=np.float64)
        if scan.shape != self.beam_angles.shape:
            raise ValueError(
                f"scan must have the shape of the beam angles {self.beam_angles.shape}, "
                f"got shape {scan.shape}"
            )
        cmd = self.core.step(
            pose,
            lms,
            scan,
            self.beam_angles,
            self.max_range,
            landmarks_mask=None if mask is None else np.asarray(mask).astype(bool),
        )
        self._last = cmd
        self._last_pose = pose.copy()
        action = np.array([cmd.v / self.v_max, cmd.omega / self.omega_max], dtype=np.float64)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------ drawing
    def attach_overlay(self, env: Any | None, *, field: bool = True) -> None:
        """Draw the explorer's state in ``env``'s frames (:func:`acslam_gym.render.attach_overlay`
        with this policy as the source; ``env=None`` detaches from the last env).

        Layers (:meth:`render_overlay`): the kept frontiers, the goal, the given-up points,
        the planned path and the attraction's aim point, and with ``field`` the potential
        field (Eq. 21-22 on the :attr:`field_grid_spec` grid around the estimated position,
        Fig. 18). The env's ``render_mode`` decides whether anything is drawn; the SLAM
        layer adds the particles, the estimate and the landmark ellipses.
        """
        if self._overlay_env is not None:
            detach_overlay(self._overlay_env, self)
            self._overlay_env = None
        self._overlay_field = bool(field)
        if env is not None:
            attach_overlay(env, self)
            self._overlay_env = env

    def render_overlay(self) -> Overlay | None:
        """The explorer's layers (the overlay protocol of :mod:`acslam_gym.render`)."""
        st = self.core.state
        if st is None:
            return None
        return Overlay(
            frontiers=st.frontiers,
            goal=st.goal,
            blacklist=st.blacklist,
            path=st.path,
            waypoint=st.waypoint,
            field=self.field_vectors() if self._overlay_field else None,
            status={"frontiers": str(len(st.frontiers))},
        )

    def field_vectors(self) -> FloatArray:
        """(n*n, 4) rows ``x, y, dx, dy`` of Eq. 21-22 around the last estimated position
        (the vector plot of Fig. 18); empty before the first step."""
        st = self.core.state
        if st is None or self._last_pose is None:
            return np.zeros((0, 4))
        half, n = self.field_grid_spec
        X, Y, U, V = self.core.field_grid(self._last_pose[:2], half, n)
        return np.column_stack([X.ravel(), Y.ravel(), U.ravel(), V.ravel()])


# ---------------------------------------------------------------------- evaluation harness
@dataclass
class EpisodeResult:
    """One exploration run of a policy, scored against the simulator's truth.

    The policy sees only observations; this record is written by :func:`run_episode` from
    ``info`` (ground truth) for scoring.

    Attributes:
        steps: env steps taken.
        sim_time_s: simulated time (s).
        wall_time_s: wall-clock time of the loop (env + SLAM + policy), s.
        cpu_time_s: CPU time of this process during the loop (s); less sensitive than the
            wall time to other processes sharing the machine.
        policy_time_s: the part of it spent in the policy's ``act``.
        coverage: final seen share of the reachable free space.
        path_length_m: distance the robot travelled (m).
        collisions: contacts with obstacles.
        done: the policy reported exploration finished (no frontier left).
        terminated, truncated: the env's flags at the last step (``terminated`` by the
            coverage threshold, ``truncated`` by the step limit).
        frontiers_left: frontiers the explorer still kept at the end (0 when done).
        n_given_up, n_reached, n_updates: the explorer's counters (0 for other policies).
        trace: per step (after each env step): ``coverage``, ``path_length``,
            ``pose_error_m``, ``n_particles`` as float arrays (T,), and ``true_pose``
            (T + 1, 3) from the reset on (for :attr:`smoothness`).
        info: the env's last ``info`` (after the last step, or the reset's).
        interrupted: the name of the signal (``"SIGINT"``, ``"SIGTERM"``) that ended the
            run early when :func:`run_episode` was asked to catch it, else None.
        episode_return: the sum of the env's rewards over the steps taken.
        stop_reason: what the ``stop`` hook of :func:`run_episode` returned to end the
            run, else None.
        error: ``"Type: message"`` of the exception (one of ``catch``) that ended the run,
            else None.
    """

    steps: int
    sim_time_s: float
    wall_time_s: float
    cpu_time_s: float
    policy_time_s: float
    coverage: float
    path_length_m: float
    collisions: int
    done: bool
    terminated: bool
    truncated: bool
    frontiers_left: int
    n_given_up: int
    n_reached: int
    n_updates: int
    trace: dict[str, FloatArray] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    interrupted: str | None = None
    episode_return: float = 0.0
    stop_reason: str | None = None
    error: str | None = None

    def steps_to(self, fraction: float) -> int | None:
        """First step (1-based) at which the coverage reached ``fraction``, or None."""
        cov = self.trace.get("coverage")
        if cov is None or cov.size == 0:
            return None
        hit = np.flatnonzero(cov >= fraction)
        return int(hit[0]) + 1 if hit.size else None

    def path_to(self, fraction: float) -> float | None:
        """Path length (m) travelled when the coverage reached ``fraction``, or None."""
        k = self.steps_to(fraction)
        return None if k is None else float(self.trace["path_length"][k - 1])

    @property
    def smoothness(self) -> PathSmoothness:
        """Heading change and length of the true path (:func:`acslam_gym.paths.path_smoothness`,
        from the reset's pose on)."""
        return path_smoothness(self.trace.get("true_pose", np.zeros((0, 3))))

    def mean_of(self, key: str) -> float:
        """Mean of a trace (NaN-aware; NaN if empty)."""
        v = self.trace.get(key)
        if v is None or v.size == 0 or not np.any(np.isfinite(v)):
            return float("nan")
        return float(np.nanmean(v))


def run_episode(
    env: Any,
    policy: Any,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
    stop_on_terminated: bool = False,
    callback: Callable[[int, Mapping[str, Any], dict[str, Any]], None] | None = None,
    catch_interrupt: bool = False,
    act: Callable[[Mapping[str, Any], dict[str, Any]], Any] | None = None,
    on_reset: Callable[[Mapping[str, Any], dict[str, Any]], None] | None = None,
    stop: Callable[[int, float], str | None] | None = None,
    catch: tuple[type[BaseException], ...] = (),
) -> EpisodeResult:
    """Reset ``env`` and run ``policy`` until it is done, the step cap, or truncation.

    The one episode loop of the scripts (the demo, Table 2, the benchmarks, the training
    script's validation runs). ``policy`` needs ``act(observation)`` and, if it keeps
    state, ``reset()`` (called after the env's reset); a ``done`` property (as on
    :class:`FrontierExplorer`) ends the run when it turns true. ``act(observation, info)``,
    if given, replaces ``policy.act`` (e.g. an SB3 model's ``predict`` with the action mask
    from ``info``). The env's ``terminated`` (``ACSLAMExplore-v0``: the coverage threshold)
    only ends the run with ``stop_on_terminated``: the explorer's own end is "no frontier
    left" (Section 4), and this env stays valid after the flag. ``on_reset(observation,
    info)`` runs once after the reset, ``callback(step, observation, info)`` after every
    env step (progress bars, GIF frames, per-control-step traces). With
    ``catch_interrupt`` a ``KeyboardInterrupt`` (Ctrl-C, or SIGTERM turned into one) ends
    the run after the last finished step and the result says so in ``interrupted``: the
    caller writes what was done, then stops. ``stop(steps, elapsed_s)``, if given, is asked
    before every step (steps taken, wall seconds since the reset): a reason it returns ends
    the run (``stop_reason``; e.g. a real robot's time budget). An exception of a type in
    ``catch`` raised by a step ends the run the same way (``error``; e.g. a device that
    stopped answering). Keys the env's ``info`` lacks (a real robot has no true coverage)
    read as NaN.

    Returns:
        :class:`EpisodeResult`.
    """
    if max_steps is not None and (int(max_steps) != max_steps or max_steps < 0):
        raise ValueError(f"max_steps must be an integer >= 0 or None, got {max_steps!r}")
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(policy, "reset"):
        policy.reset()
    if on_reset is not None:
        on_reset(obs, info)
    if act is None:
        def act(observation: Mapping[str, Any], _info: dict[str, Any]) -> Any:
            return policy.act(observation)
    cov: list[float] = []
    path: list[float] = []
    perr: list[float] = []
    npart: list[float] = []
    poses: list[NDArray[np.float64]] = []
    if "true_pose" in info:
        poses.append(np.asarray(info["true_pose"], dtype=np.float64))
    steps = 0
    terminated = truncated = False
    t_policy = 0.0
    total = 0.0
    t0 = time.perf_counter()
    c0 = time.process_time()
    interrupted = stop_reason = error = None
    try:
        while max_steps is None or steps < max_steps:
            if stop is not None:
                stop_reason = stop(steps, time.perf_counter() - t0)
                if stop_reason is not None:
                    break
            t1 = time.perf_counter()
            action = act(obs, info)
            t_policy += time.perf_counter() - t1
            if getattr(policy, "done", False):
                break
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            steps += 1
            cov.append(float(info.get("coverage", np.nan)))
            path.append(float(info.get("path_length", np.nan)))
            perr.append(float(info.get("pose_error_m", np.nan)))
            npart.append(float(info.get("n_particles", np.nan)))
            if "true_pose" in info:
                poses.append(np.asarray(info["true_pose"], dtype=np.float64))
            if callback is not None:
                callback(steps, obs, info)
            if truncated or (terminated and stop_on_terminated):
                break
    except KeyboardInterrupt as exc:
        if not catch_interrupt:
            raise
        interrupted = str(exc.args[0]) if exc.args else "SIGINT"
    except catch as exc:
        error = f"{type(exc).__name__}: {exc}"
    # an interrupt or a caught error may come part-way through recording a step: keep the
    # steps recorded in full (after a complete run this is every step)
    steps = min(len(cov), len(path), len(perr), len(npart))
    del cov[steps:], path[steps:], perr[steps:], npart[steps:]
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    st = getattr(policy, "state", None)
    return EpisodeResult(
        steps=steps,
        sim_time_s=float(info.get("sim_time", 0.0)),
        wall_time_s=wall,
        cpu_time_s=cpu,
        policy_time_s=t_policy,
        coverage=float(info.get("coverage", np.nan)),
        path_length_m=float(info.get("path_length", np.nan)),
        collisions=int(info.get("collisions", 0)),
        done=bool(getattr(policy, "done", False)),
        terminated=bool(terminated),
        truncated=bool(truncated),
        frontiers_left=0 if st is None else int(len(st.frontiers)),
        n_given_up=0 if st is None else int(st.n_given_up),
        n_reached=0 if st is None else int(st.n_reached),
        n_updates=0 if st is None else int(st.n_updates),
        trace={
            "coverage": np.asarray(cov, dtype=np.float64),
            "path_length": np.asarray(path, dtype=np.float64),
            "pose_error_m": np.asarray(perr, dtype=np.float64),
            "n_particles": np.asarray(npart, dtype=np.float64),
            "true_pose": np.asarray(poses, dtype=np.float64).reshape(-1, 3),
        },
        info=dict(info),
        interrupted=interrupted,
        episode_return=total,
        stop_reason=stop_reason,
        error=error,
    )
