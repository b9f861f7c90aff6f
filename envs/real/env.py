"""``ACSLAMExploreReal-v0``: the exploration env on a real Pioneer 3-DX with a SICK LMS100.

:class:`ACSLAMRealSensorsEnv` is the real-robot counterpart of ``ACSLAMSensors-v0``: the same
action and observation spaces (:mod:`acslam_gym.envs.spaces`), filled from the robot's SIPs
(:class:`~acslam_gym.envs.real.arcos.ArcosClient`) and the laser's scans
(:class:`~acslam_gym.envs.real.lms100.LMS100Client`) in wall-clock time. :func:`make_real_env` (the
registered entry point) wraps it in the SLAM observation layer like ``ACSLAMExplore-v0``, so
agent code (e.g. :class:`acslam_gym.agents.explorer.FrontierExplorer`) runs unchanged::

    env = gym.make("ACSLAMExploreReal-v0", robot_port="/dev/ttyUSB0", laser_host="192.168.0.1")
    try:
        obs, info = env.reset()
        ...
    finally:
        env.close()          # stops the robot and disables its motors

There is no default device: ``robot_port`` and ``laser_host`` are required, or
``emulate=True`` runs the env on the loopback emulators (a fake Pioneer and a fake LMS100 on
a pymunk world of ``emulate_map``, started at the first reset and stopped by ``close()``)::

    env = gym.make("ACSLAMExploreReal-v0", emulate=True)    # nothing leaves the machine

A device that cannot be reached raises a
:class:`~acslam_gym.envs.real.errors.DeviceUnreachable` subclass naming the device, its
address and the reason (``PortNotFound``, ``PortPermissionDenied``, ``PortBusy``,
``NotASerialPort``, ``ConnectionRefused``, ``ConnectTimeout``, ``HostNotFound``,
``HostUnreachable``); a robot that does not answer the handshake ``HandshakeError``, a
laser that does not answer a request ``NoAnswer``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded

from acslam_gym.angles import wrap_angle
from acslam_gym.landmarks import ExtractorParams, LandmarkExtractor
from acslam_gym.lidar import LidarParams
from acslam_gym.maps import MapSpec
from acslam_gym.robot import OdometryParams, RobotParams, relative_increment
from acslam_gym.sensing import SensorStep, fill_sensor_observation
from acslam_gym.slam import SLAMParams
from acslam_gym.world import WorldConfig

from ..slam_wrapper import SLAMObservation
from ..spaces import MAX_ODOMETRY_STEP, action_space, sensor_observation_space, validate_action
from .arcos import P3DX_SH, SIP, ArcosClient
from .errors import OdometryError, ReadTimeout, RealRobotError, ScanTimeout
from .lms100 import LMS100Client, Scan
from .sopas import normalize_dialect

__all__ = [
    "FACTORY_LASER_HOST",
    "USUAL_ROBOT_PORT",
    "ACSLAMRealSensorsEnv",
    "make_real_env",
]

log = logging.getLogger(__name__)

#: The LMS100's factory IP address (for messages and docs: never used unless given).
FACTORY_LASER_HOST = "192.168.0.1"
#: The usual USB-serial adapter of a Pioneer's host cable (for messages and docs).
USUAL_ROBOT_PORT = "/dev/ttyUSB0"
#: Largest time shift (s) applied when extrapolating a SIP pose to a scan's arrival.
MAX_EXTRAPOLATION_S = 0.2


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _advance(pose: tuple[float, float, float], v: float, omega: float,
             dt: float) -> tuple[float, float, float]:
    """Pose after driving (v, omega) for dt seconds along an exact arc."""
    x, y, th = pose
    dth = omega * dt
    if abs(dth) < 1e-9:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    r = v / omega
    return (x + r * (math.sin(th + dth) - math.sin(th)),
            y - r * (math.cos(th + dth) - math.cos(th)), float(wrap_angle(th + dth)))


class ACSLAMRealSensorsEnv(gym.Env):
    """``ACSLAMExploreReal-v0``: the exploration env on a real Pioneer 3-DX with a SICK LMS100.

    ## Description
    A real Pioneer 3-DX (ARCOS firmware, serial link or ``socket://`` for the vendor
    simulator and the emulator) carrying a SICK LMS100 (SOPAS over TCP, CoLa-A or CoLa-B),
    seen through the observation of ``ACSLAMSensors-v0``: the laser scan, the odometry
    increment and the landmarks extracted from the scan. Nothing is simulated: a step takes
    wall-clock time. ``gym.make("ACSLAMExploreReal-v0")`` returns this env in the SLAM
    observation layer (:class:`ACSLAMExploreRealEnv`, a
    :class:`~acslam_gym.envs.slam_wrapper.SLAMObservation` that shows this card: it adds the
    keys and ``info`` entries of ``ACSLAMExplore-v0``'s estimate); ``env.unwrapped`` is this
    raw env, and ``slam=False`` gives it alone. No Gymnasium wrapper is added.

    **Safety**: on :meth:`close`, on any exception inside :meth:`step` or :meth:`reset`
    (including ``KeyboardInterrupt``) the robot is sent STOP, zero velocities and ENABLE 0
    (motors disabled); after that :meth:`step` raises ``gymnasium.error.ResetNeeded``. The
    ARCOS client zeroes the velocity by itself if no command comes for ``command_timeout``
    s, and the robot's own watchdog stops it 2 s after its last packet. ``v_max`` and
    ``omega_max`` are the speed caps: actions cannot exceed them.

    ## Action Space
    ``Box(-1, 1, (2,), float32)`` as in the simulated env: normalised ``(v, omega)``;
    ``v = a[0] * v_max`` (0.4 m/s) and ``omega = a[1] * omega_max`` (1.5 rad/s), sent as
    ARCOS VEL (mm/s) and RVEL (deg/s), i.e. rounded to 1 mm/s and 1 deg/s. Values outside
    [-1, 1] are clipped; NaN, inf or a wrong shape raise ``ValueError`` (and stop the robot).

    ## Observation Space
    The ``Dict`` of ``acslam_gym.envs.spaces.sensor_observation_space(n_beams, max_range,
    max_landmarks)`` (identical to ``ACSLAMSensors-v0`` with the default arguments):

    | key | shape | meaning |
    |-----|-------|---------|
    | ``scan`` | (181,) | ranges (m), laser frame, beams at -90..+90 deg every 1 deg |
    | ``odometry`` | (3,) | (dx, dy, dtheta) since the last step, previous robot frame |
    | ``landmarks`` | (16, 2) | extracted landmark (range m, bearing rad), robot frame |
    | ``landmark_mask`` | (16,) int8 | 1 where the row of ``landmarks`` is an observation |

    * ``scan``: the LMS100 sends 541 beams over 270 deg (0.5 deg; 1081 at 0.25 deg). For
      each env beam angle (``linspace(-fov/2, fov/2, n_beams)``) the LMS beam nearest in
      angle is taken (no interpolation; ties go to the lower angle; the default angles are
      LMS beams exactly). Env beams outside the laser's field of view raise ``ValueError``
      at reset. No-echo readings (NaN from the client: raw values 0..15) are reported as
      ``max_range``, and ranges are clipped to ``[0, max_range]`` (1.10 m, the paper's LRF:
      the LMS100 sees 20 m, the SLAM and explorer parameters are the paper's).
    * ``odometry``: the body-frame increment (:func:`acslam_gym.robot.relative_increment`)
      between the odometry poses of successive steps. Each pose is the newest SIP's,
      extrapolated with the SIP's wheel velocities to the arrival time of the scan used in
      the same step (at most 0.2 s; ``extrapolate_odometry=False`` turns this off), so
      odometry and landmarks refer to the same instant. An increment beyond 1 m raises
      ``OdometryError``.
    * ``landmarks``: :class:`acslam_gym.landmarks.LandmarkExtractor` (the simulated env's
      extractor) on the resampled scan with the NaNs kept (invalid readings, never part of
      a cluster) and ``max_range``; observations are moved from the laser frame into the
      robot frame with ``laser_pose``. The nearest ``max_landmarks`` are kept.

    ## Rewards
    Always 0: the coverage of the real world is unknown (no ground-truth map), and
    ``info["coverage"]`` is NaN. Score runs from the SLAM map (``n_est_landmarks``), the path
    and, on the emulator, against the emulated world (``scripts/real.py`` does).

    ## Starting State
    Wherever the robot stands. :meth:`reset` (re)connects both devices (laser first, then
    the robot, whose motors are enabled last), zeroes the odometry (``info["odometry_pose"]``
    starts at (0, 0, 0)) and waits for a first SIP and scan. The SLAM layer starts its
    estimate at ``start_pose`` (default: the centre of ``arena_size``, heading 0), the
    frame in which ``est_pose`` is reported.

    ## Episode End
    Never by the env: ``terminated`` and ``truncated`` are always False and no step limit is
    registered. The caller stops (time budget, the explorer's ``done``, Ctrl-C) and calls
    :meth:`close`. A device failure raises a ``RealRobotError`` (``ConnectionLost``,
    ``ScanTimeout``, ``ReadTimeout``, ``OdometryError``, ...) after stopping the robot.

    ## Timing
    :meth:`step` sends the velocity, sleeps until the control period (``control_period``,
    0.1 s) since the previous step's tick has elapsed (a fixed-rate schedule: the agent's
    compute time is part of the period; after an overrun of more than one period the
    schedule restarts from now), then waits for a SIP and a scan that arrived since the
    previous step, at most ``sensor_timeout`` s in all. If they are more than
    ``halt_timeout`` s (0.3) late, the robot is halted (zero velocity) while the env waits:
    it never drives on blind for longer. No SIP in time raises ``ReadTimeout``; a stalled
    scan stream (halted as well) reconnects the laser up to ``laser_reconnects`` times with
    back-off, and raises ``ScanTimeout`` if that fails. The next action drives again.

    ## Info
    ``odometry`` (3,) float64, ``odometry_pose`` (x, y, theta) since reset, ``landmark_obs``
    (n, 2), ``landmark_ids`` (n,) all -1 (no ground truth), ``landmarks_dropped``,
    ``battery_v``, ``stalled`` (the SIP's stall bits), ``estop``, ``motors_enabled``, ``sip``
    (the :class:`~acslam_gym.envs.real.arcos.SIP`), ``command`` (v m/s, omega rad/s actually sent),
    ``scan_counter`` (the device's), ``scans_received`` / ``sips_received`` since reset,
    ``scans_skipped`` (arrived but superseded), ``scan_rate_hz`` / ``sip_rate_hz`` (since
    reset), ``laser_reconnects``, ``scan_age_s`` (age of the scan when the step returned),
    ``step_time_s``, ``overruns`` (late steps), ``halts`` (steps in which the robot was
    halted for late sensors), ``sim_time`` (wall-clock s since reset),
    ``path_length`` (m, from odometry), ``collisions`` (stall onsets), ``in_contact``
    (= ``stalled``), ``coverage`` (NaN), ``start_pose``. There is no ``true_pose``.

    ## Arguments
    ``gym.make("ACSLAMExploreReal-v0", robot_port="/dev/ttyUSB0", laser_host="192.168.0.1",
    laser_port=2111, dialect="cola-a", slam=True, filter="acslam", ...)`` or
    ``gym.make("ACSLAMExploreReal-v0", emulate=True, emulate_map="case1")``

    * ``robot_port`` (required unless ``emulate``): serial device of the Pioneer, or
      ``socket://host:port`` (vendor simulator on port 8101); ``baudrate`` 9600 (ARCOS
      default).
    * ``laser_host`` (required unless ``emulate``; the LMS100's factory address is
      192.168.0.1), ``laser_port``: the LMS100 (2111 speaks CoLa-A; 2112 the dialect set
      with ``sWN EIHstCola``); ``dialect`` ``"cola-a"`` or ``"cola-b"``.
    * ``emulate`` (False): run on the loopback emulators instead (``robot_port`` and
      ``laser_host`` must then be left out); ``emulate_map`` (a preset, ``"procedural"``, a
      ``.png`` / ``.yaml`` path or a ``MapSpec``; its size and start pose become the
      default ``arena_size`` and ``start_pose``) and ``emulate_seed`` (0) choose the world.
    * ``control_period`` (0.1 s), ``v_max`` (0.4 m/s), ``omega_max`` (1.5 rad/s): the
      action scale and speed caps (at most the P3-DX's 2.2 m/s and 500 deg/s),
      ``robot_radius`` (0.25 m, for the explorer).
    * ``n_beams`` (181), ``fov`` (pi), ``max_range`` (1.10 m): the scan of the observation;
      ``max_landmarks`` (16); ``extractor`` (``ExtractorParams``); ``laser_pose`` (x, y,
      yaw) of the laser in the robot frame (default (0, 0, 0)).
    * ``odometry_noise``: ``OdometryParams`` describing the encoders' noise to the SLAM
      layer (default the paper's; ``OdometryParams.noiseless()`` selects the noise-free SLAM
      preset).
    * ``arena_size`` ((20, 20) m) and ``start_pose``: bound and anchor of the SLAM frame
      (``est_pose`` lies in ``[-5, w + 5] x [-5, h + 5]``).
    * Timeouts (s): ``connect_timeout`` (2.0: each handshake reply and each SOPAS answer),
      ``sensor_timeout`` (1.0: fresh SIP / scan per step), ``halt_timeout`` (0.3: halt the
      robot while sensors are this late), ``laser_ready_timeout`` (30.0:
      LMS100 reaching state 7), ``sip_silence_timeout`` (2.0: link declared lost),
      ``command_timeout`` (1.0: velocity zeroed without commands); ``laser_reconnects`` (3)
      and ``laser_backoff`` (0.5 s, doubled per attempt up to 4 s).
    * ``extrapolate_odometry`` (True): see Observation Space.

    ## Version History
    * v0: initial release (Pioneer 3-DX + LMS100; 180-degree 1-degree resampling; reward 0,
      coverage NaN).
    """

    metadata = {"render_modes": [], "render_fps": 10}

    def __init__(
        self,
        robot_port: str | None = None,
        laser_host: str | None = None,
        laser_port: int = 2111,
        dialect: str = "cola-a",
        *,
        emulate: bool = False,
        emulate_map: Any = None,
        emulate_seed: int = 0,
        baudrate: int = 9600,
        control_period: float = 0.1,
        v_max: float = 0.4,
        omega_max: float = 1.5,
        robot_radius: float = 0.25,
        n_beams: int = 181,
        fov: float = math.pi,
        max_range: float = 1.10,
        max_landmarks: int = 16,
        extractor: ExtractorParams | None = None,
        odometry_noise: OdometryParams | None = None,
        laser_pose: Sequence[float] = (0.0, 0.0, 0.0),
        arena_size: tuple[float, float] | None = None,
        start_pose: Sequence[float] | None = None,
        connect_timeout: float = 2.0,
        sensor_timeout: float = 1.0,
        halt_timeout: float = 0.3,
        laser_ready_timeout: float = 30.0,
        sip_silence_timeout: float = 2.0,
        command_timeout: float = 1.0,
        laser_reconnects: int = 3,
        laser_backoff: float = 0.5,
        extrapolate_odometry: bool = True,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"ACSLAMExploreReal-v0 renders nothing; render_mode must be None, "
                             f"got {render_mode!r}")
        self.emulation: Any = None  # the running loopback rig (emulate=True)
        self._sim_world: Any = None
        if emulate:
            if robot_port is not None or laser_host is not None:
                raise ValueError("emulate=True starts its own loopback robot and laser; leave "
                                 f"out robot_port ({robot_port!r}) and laser_host "
                                 f"({laser_host!r})")
            from acslam_gym.maps import DEFAULT_MAP

            from .sim_world import SimulatorWorld

            self._sim_world = SimulatorWorld(DEFAULT_MAP if emulate_map is None else emulate_map,
                                             WorldConfig(), seed=int(emulate_seed))
            spec = self._sim_world.spec
            robot_port, laser_host = "socket://127.0.0.1", "127.0.0.1"  # ports set at reset
            if arena_size is None:
                arena_size = spec.size
                if start_pose is None:
                    start_pose = spec.start_pose
        else:
            if emulate_map is not None:
                raise ValueError(f"emulate_map is only used with emulate=True, got "
                                 f"{emulate_map!r}")
            missing = [name for name, v in (("robot_port", robot_port), ("laser_host", laser_host))
                       if v is None]
            if missing:
                raise ValueError(
                    f"ACSLAMExploreReal-v0 needs {' and '.join(missing)}: robot_port is the "
                    f"Pioneer's serial device (e.g. {USUAL_ROBOT_PORT!r}) or socket://host:port, "
                    f"laser_host the LMS100's address (factory default {FACTORY_LASER_HOST}); "
                    "or pass emulate=True for the loopback emulators: "
                    'gym.make("ACSLAMExploreReal-v0", emulate=True)')
            if not isinstance(robot_port, str) or not robot_port:
                raise ValueError(f"robot_port must be a serial device or socket://host:port, "
                                 f"got {robot_port!r}")
            if not isinstance(laser_host, str) or not laser_host:
                raise ValueError(f"laser_host must be a host name or IP address, got "
                                 f"{laser_host!r}")
        if arena_size is None:
            arena_size = (20.0, 20.0)
        if int(laser_port) != laser_port or not 0 < int(laser_port) < 65536:
            raise ValueError(f"laser_port must be a TCP port 1..65535, got {laser_port!r}")
        self.control_period = _positive("control_period", control_period)
        v_max = _positive("v_max", v_max)
        omega_max = _positive("omega_max", omega_max)
        if v_max > P3DX_SH.max_velocity_mm_s / 1000.0:
            raise ValueError(f"v_max must be <= the P3-DX cap of 2.2 m/s, got {v_max!r}")
        if omega_max > math.radians(P3DX_SH.max_rot_velocity_deg_s):
            raise ValueError(f"omega_max must be <= the P3-DX cap of 500 deg/s (8.73 rad/s), "
                             f"got {omega_max!r}")
        if int(max_landmarks) != max_landmarks or max_landmarks < 1:
            raise ValueError(f"max_landmarks must be an integer >= 1, got {max_landmarks!r}")
        lp = np.asarray(laser_pose, dtype=np.float64)
        if lp.shape != (3,) or not np.all(np.isfinite(lp)):
            raise ValueError(f"laser_pose must be 3 finite numbers (x m, y m, yaw rad), got "
                             f"{laser_pose!r}")
        if int(laser_reconnects) != laser_reconnects or laser_reconnects < 0:
            raise ValueError(f"laser_reconnects must be an integer >= 0, got {laser_reconnects!r}")
        self.robot_port = robot_port
        self.baudrate = int(baudrate)
        self.laser_host = laser_host
        self.laser_port = int(laser_port)
        self.dialect = normalize_dialect(dialect)
        self.connect_timeout = _positive("connect_timeout", connect_timeout)
        self.sensor_timeout = _positive("sensor_timeout", sensor_timeout)
        self.halt_timeout = min(_positive("halt_timeout", halt_timeout), self.sensor_timeout)
        self.laser_ready_timeout = _positive("laser_ready_timeout", laser_ready_timeout)
        self.sip_silence_timeout = _positive("sip_silence_timeout", sip_silence_timeout)
        self.command_timeout = _positive("command_timeout", command_timeout)
        self.laser_reconnects = int(laser_reconnects)
        self.laser_backoff = _positive("laser_backoff", laser_backoff)
        self.extrapolate_odometry = bool(extrapolate_odometry)
        self._sim_world_seed = int(emulate_seed)
        self.laser_pose = (float(lp[0]), float(lp[1]), float(wrap_angle(lp[2])))
        self.render_mode = None
        lidar = LidarParams(n_beams=int(n_beams), fov=float(fov), max_range=float(max_range))
        #: The geometry the agents and the SLAM layer read (nothing is simulated).
        self.world_config = WorldConfig(
            dt=self.control_period,
            robot=RobotParams(radius=_positive("robot_radius", robot_radius), v_max=v_max,
                              omega_max=omega_max),
            lidar=lidar,
            odometry=odometry_noise or OdometryParams(),
            extractor=extractor or ExtractorParams(),
        )
        w, h = (float(arena_size[0]), float(arena_size[1]))
        start = (0.5 * w, 0.5 * h, 0.0) if start_pose is None else tuple(
            float(v) for v in start_pose)
        #: The arena: its size bounds the SLAM estimate, ``start_pose`` anchors it. It holds
        #: no walls and no landmarks: the real map is unknown.
        self.map_spec = MapSpec(name="real", size=(w, h), walls=np.zeros((0, 4)),
                                landmarks=np.zeros((0, 3)), start_pose=start)
        self.start_pose = self.map_spec.start_pose
        self.beam_angles = lidar.angles
        self.max_range = float(lidar.max_range)
        self.max_landmarks = int(max_landmarks)
        self.action_space = action_space()
        self.observation_space = sensor_observation_space(lidar.n_beams, self.max_range,
                                                          self.max_landmarks)
        self._extractor = LandmarkExtractor(self.beam_angles, self.max_range,
                                            self.world_config.extractor)
        self._robot: ArcosClient | None = None
        self._laser: LMS100Client | None = None
        self._needs_reset = True
        self._beam_index: dict[tuple[int, float, float], np.ndarray] = {}
        self._prev_pose = (0.0, 0.0, 0.0)
        self._origin = (0.0, 0.0, 0.0)
        self._tick = 0.0
        self._t0 = 0.0
        self._steps = 0
        self._path = 0.0
        self._collisions = 0
        self._was_stalled = False
        self._overruns = 0
        self._halts = 0
        self._halted = False
        self._command = (0.0, 0.0)
        self._sips0 = 0
        self._scans0 = 0
        self._estop_warned = False
        #: How often the robot was stopped by the safety path (exceptions, Ctrl-C).
        self.stop_events = 0
        #: The last step's sensor output (``landmark_ids`` and ``true_pose`` are None: no
        #: ground truth); None before the first reset.
        self.sensor_step: SensorStep | None = None

    # ----------------------------------------------------------------- properties
    @property
    def robot(self) -> ArcosClient | None:
        """The connected :class:`ArcosClient` (None before reset / after close)."""
        return self._robot

    @property
    def laser(self) -> LMS100Client | None:
        """The connected :class:`LMS100Client` (None before reset / after close)."""
        return self._laser

    # ----------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"unknown reset option(s) {sorted(options)}; "
                             "ACSLAMExploreReal-v0 takes none")
        try:
            return self._connect()
        except BaseException as e:
            self._emergency_stop(f"{type(e).__name__} during reset")
            raise

    def step(self, action):
        if self._needs_reset or self._robot is None or self._laser is None:
            raise ResetNeeded("ACSLAMExploreReal-v0: call reset() first (the robot is stopped "
                              "after close() or a failure)")
        t_start = time.monotonic()
        try:
            a = np.clip(validate_action(action), -1.0, 1.0)
            rp = self.world_config.robot
            self._halted = False
            self._command = self._robot.set_velocity(float(a[0]) * rp.v_max,
                                                     float(a[1]) * rp.omega_max)
            self._wait_period()
            sip, scan = self._read_sensors()
            pose = self._pose_at(sip, scan)
            odo = relative_increment(np.array(self._prev_pose), np.array(pose))
            if abs(odo[0]) > MAX_ODOMETRY_STEP or abs(odo[1]) > MAX_ODOMETRY_STEP:
                raise OdometryError(f"odometry increment {odo.tolist()} in one step exceeds "
                                    f"{MAX_ODOMETRY_STEP} m (SIP pose {sip.pose})")
            self._prev_pose = pose
            self._steps += 1
            self._path += math.hypot(odo[0], odo[1])
            if sip.stalled and not self._was_stalled:
                self._collisions += 1
            self._was_stalled = sip.stalled
            obs, info = self._observe(sip, scan, odo, pose)
            info["step_time_s"] = time.monotonic() - t_start
        except BaseException as e:
            self._emergency_stop(f"{type(e).__name__} in step")
            raise
        return obs, 0.0, False, False, info

    def close(self) -> None:
        """Stop the robot, disable its motors, close both links (and stop the emulators of
        ``emulate=True``). Never raises."""
        self._needs_reset = True
        self._disconnect()
        rig, self.emulation = self.emulation, None
        if rig is not None:
            rig.stop()
        super().close()

    # ----------------------------------------------------------------- devices
    def _start_emulation(self) -> None:
        """``emulate=True``: start the fake devices once and point the env at them."""
        if self._sim_world is None or self.emulation is not None:
            return
        from .emulation import Emulation

        self.emulation = Emulation.start(self._sim_world, self.dialect,
                                         seed=int(self._sim_world_seed))
        self.robot_port = self.emulation.robot.url
        self.laser_host, self.laser_port = self.emulation.laser.address

    def _connect(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        self._needs_reset = True
        self._disconnect()
        self._start_emulation()
        laser = LMS100Client(
            self.laser_host, self.laser_port, self.dialect, timeout=self.connect_timeout,
            ready_timeout=self.laser_ready_timeout, max_reconnects=self.laser_reconnects,
            backoff_initial=self.laser_backoff, backoff_max=max(self.laser_backoff, 4.0),
            min_scan_timeout=self.sensor_timeout, on_stall=self._on_laser_stall)
        self._laser = laser
        laser.start()
        robot = ArcosClient(
            self.robot_port, self.baudrate, timeout=self.connect_timeout,
            sip_silence_timeout=self.sip_silence_timeout, command_timeout=self.command_timeout)
        self._robot = robot
        robot.connect()
        log.info("connected: robot %s (%s), laser %s:%d (%s)", self.robot_port, robot.identity,
                 self.laser_host, self.laser_port, self.dialect)
        self._command = robot.set_velocity(0.0, 0.0)
        self._halted = False
        sip, scan = self._read_sensors()
        pose = self._pose_at(sip, scan)
        self._origin = self._prev_pose = pose
        self._t0 = self._tick = time.monotonic()
        self._steps = 0
        self._path = 0.0
        self._collisions = 0
        self._overruns = 0
        self._halts = 0
        self._was_stalled = sip.stalled
        self._sips0 = robot.stats["sips"]
        self._scans0 = laser.stats["scans"]
        self._estop_warned = False
        self._needs_reset = False
        return self._observe(sip, scan, np.zeros(3), pose)

    def _disconnect(self) -> None:
        robot, self._robot = self._robot, None
        laser, self._laser = self._laser, None
        if robot is not None:
            robot.close()  # STOP, VEL 0, RVEL 0, ENABLE 0, CLOSE; never raises
        if laser is not None:
            laser.close()

    def _emergency_stop(self, reason: str) -> None:
        """Stop the robot and disable its motors (best effort; never raises)."""
        self._needs_reset = True
        robot = self._robot
        if robot is None:
            return
        self.stop_events += 1
        try:
            robot.stop()
            log.warning("robot stopped, motors disabled (%s)", reason)
        except RealRobotError as e:
            log.error("could not stop the robot (%s): %s", reason, e)

    def _on_laser_stall(self, why: str) -> None:
        self._halt(f"laser stalled ({why}); it reconnects")

    def _halt(self, reason: str) -> None:
        """Zero the velocity (motors stay enabled) once per step while sensors are late."""
        robot = self._robot
        if self._halted or robot is None or not robot.connected:
            return
        self._halted = True
        self._halts += 1
        self._command = robot.set_velocity(0.0, 0.0)
        log.warning("robot halted: %s", reason)

    def _wait_period(self) -> None:
        self._tick += self.control_period
        now = time.monotonic()
        if self._tick > now:
            time.sleep(self._tick - now)
        elif now - self._tick > self.control_period:
            self._overruns += 1
            log.debug("step late by %.3f s: control schedule restarted", now - self._tick)
            self._tick = now

    def _read_sensors(self) -> tuple[SIP, Scan]:
        """A SIP and a scan that arrived since the last call; the robot is halted once they
        are ``halt_timeout`` late, and the wait fails after ``sensor_timeout``."""
        robot, laser = self._robot, self._laser
        assert robot is not None and laser is not None
        start = time.monotonic()
        halt_at, end = start + self.halt_timeout, start + self.sensor_timeout
        try:
            sip = robot.read_sip(timeout=self.halt_timeout)
        except ReadTimeout:
            self._halt(f"no SIP for {self.halt_timeout:.2f} s")
            sip = robot.read_sip(timeout=max(end - time.monotonic(), 1e-3))
        scan = None
        if not self._halted:
            try:
                scan = laser.read_scan(timeout=max(halt_at - time.monotonic(), 0.0),
                                       recover=False)
            except ScanTimeout:
                self._halt(f"no scan for {time.monotonic() - start:.2f} s")
        if scan is None:  # the full wait, reconnecting the laser if it stays silent
            scan = laser.read_scan(timeout=max(end - time.monotonic(), 1e-3))
        return sip, scan

    def _pose_at(self, sip: SIP, scan: Scan) -> tuple[float, float, float]:
        """The odometry pose at the scan's arrival (SIP pose extrapolated, see the card)."""
        pose = (float(sip.x), float(sip.y), float(sip.theta))
        if not self.extrapolate_odometry or sip.timestamp is None or scan.received_at is None:
            return pose
        dt = min(max(scan.received_at - sip.timestamp, -MAX_EXTRAPOLATION_S),
                 MAX_EXTRAPOLATION_S)
        return _advance(pose, sip.velocity, sip.omega, dt)

    # ----------------------------------------------------------------- observation
    def beam_index(self, scan: Scan) -> np.ndarray:
        """Index of the LMS beam used for each env beam (nearest in angle; ties to the lower
        angle). Raises ``ValueError`` if an env beam lies outside the laser's field of view."""
        key = (scan.num_points, round(float(scan.angles[0]), 9), round(float(scan.angles[-1]), 9))
        idx = self._beam_index.get(key)
        if idx is not None:
            return idx
        if scan.num_points < 2:
            raise ValueError(f"the laser sent {scan.num_points} beams; need at least 2")
        diff = np.abs(np.asarray(wrap_angle(scan.angles[None, :] - self.beam_angles[:, None])))
        idx = diff.argmin(axis=1)
        worst = diff[np.arange(idx.size), idx]
        step = float(np.median(np.abs(np.diff(scan.angles))))
        bad = np.flatnonzero(worst > 0.5 * step + 1e-6)
        if bad.size:
            raise ValueError(
                f"env beams at {np.degrees(self.beam_angles[bad[[0, -1]]]).round(1).tolist()} "
                f"deg lie outside the laser's field of view "
                f"({math.degrees(scan.angles[0]):.1f}..{math.degrees(scan.angles[-1]):.1f} "
                f"deg); lower fov (now {math.degrees(self.world_config.lidar.fov):.1f} deg)")
        idx.setflags(write=False)
        self._beam_index[key] = idx
        return idx

    def process_scan(self, scan: Scan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Turn one LMS scan into the env's view of it (no device access).

        Returns ``(scan_obs, raw, landmark_obs)``: the observation's ranges (B,) (no echo ->
        ``max_range``, clipped to ``[0, max_range]``), the resampled raw ranges (B,) (NaN
        kept) and every extracted landmark as (range, bearing) rows in the robot frame.
        """
        raw = np.asarray(scan.ranges, dtype=np.float64)[self.beam_index(scan)]
        mr = self.max_range
        scan_obs = np.where(np.isfinite(raw), np.clip(raw, 0.0, mr), mr)
        lms = self._extractor.extract(raw)  # NaN = invalid; >= max_range = no hit
        n = len(lms)
        lm_obs = np.empty((n, 2))
        if n:
            lx, ly, lth = self.laser_pose
            px, py = lms.ranges * np.cos(lms.bearings), lms.ranges * np.sin(lms.bearings)
            c, s = math.cos(lth), math.sin(lth)
            rx, ry = lx + c * px - s * py, ly + s * px + c * py
            lm_obs[:, 0] = np.hypot(rx, ry)
            lm_obs[:, 1] = wrap_angle(np.arctan2(ry, rx))
        return scan_obs, raw, lm_obs

    def _observe(self, sip: SIP, scan: Scan, odo: np.ndarray,
                 pose: tuple[float, float, float]) -> tuple[dict[str, np.ndarray],
                                                             dict[str, Any]]:
        scan_obs, _, lm_obs = self.process_scan(scan)
        step = SensorStep(odometry=np.asarray(odo, dtype=np.float64), landmarks=lm_obs,
                          landmark_ids=None, scan=scan_obs).nearest(self.max_landmarks)
        self.sensor_step = step
        obs = fill_sensor_observation(step, self.max_landmarks,
                                      float(self.observation_space["landmarks"].high[0, 0]))
        assert self._robot is not None and self._laser is not None
        now = time.monotonic()
        elapsed = now - self._t0
        rstats, lstats = self._robot.stats, self._laser.stats
        sips = rstats["sips"] - self._sips0
        scans = lstats["scans"] - self._scans0
        ox, oy, oth = self._origin
        c, s = math.cos(oth), math.sin(oth)
        dx, dy = pose[0] - ox, pose[1] - oy
        info: dict[str, Any] = {
            "odometry": step.odometry,
            "odometry_pose": np.array([c * dx + s * dy, -s * dx + c * dy,
                                       float(wrap_angle(pose[2] - oth))]),
            "landmark_obs": step.landmarks,
            "landmark_ids": np.full(len(step), -1, dtype=np.int64),
            "landmarks_dropped": step.landmarks_dropped,
            "battery_v": float(sip.battery_v),
            "stalled": bool(sip.stalled),
            "estop": bool(sip.estop),
            "motors_enabled": bool(sip.motors_enabled),
            "sip": sip,
            "command": self._command,
            "scan_counter": int(scan.scan_counter),
            "scans_received": int(scans),
            "sips_received": int(sips),
            "scans_skipped": int(lstats["scans_skipped"]),
            "scan_rate_hz": scans / elapsed if elapsed > 0 else math.nan,
            "sip_rate_hz": sips / elapsed if elapsed > 0 else math.nan,
            "laser_reconnects": int(self._laser.reconnects),
            "scan_age_s": now - scan.received_at if scan.received_at is not None else math.nan,
            "step_time_s": 0.0,
            "overruns": self._overruns,
            "halts": self._halts,
            "steps": self._steps,
            "sim_time": elapsed,
            "path_length": self._path,
            "collisions": self._collisions,
            "in_contact": bool(sip.stalled),
            "coverage": math.nan,
            "start_pose": np.array(self.start_pose),
        }
        if sip.estop and not self._estop_warned:
            log.warning("the robot reports its e-stop pressed: it will not move")
        self._estop_warned = bool(sip.estop)
        return obs, info


class ACSLAMExploreRealEnv(SLAMObservation):
    # what gym.make("ACSLAMExploreReal-v0") returns; help(env) shows the id's card
    __doc__ = ACSLAMRealSensorsEnv.__doc__


def make_real_env(
    slam: bool = True,
    filter: str = "acslam",
    slam_params: SLAMParams | None = None,
    max_map_landmarks: int = 64,
    estimate: str = "best",
    **kwargs: Any,
) -> gym.Env:
    """Build ``ACSLAMExploreReal-v0``: :class:`ACSLAMRealSensorsEnv` (``**kwargs``, see its
    env card) wrapped in :class:`~acslam_gym.envs.slam_wrapper.SLAMObservation` running ``filter``
    (it
    anchors the estimate at ``info["start_pose"]``: there is no ground truth), the same layer
    and observation as ``ACSLAMExplore-v0``; ``slam=False`` returns the raw sensor env.

    Nothing connects until ``reset()``.
    """
    env = ACSLAMRealSensorsEnv(**kwargs)
    if not slam:
        return env
    return ACSLAMExploreRealEnv(env, filter=filter, params=slam_params,
                                max_map_landmarks=max_map_landmarks, estimate=estimate)
