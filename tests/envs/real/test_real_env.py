"""ACSLAMExploreReal-v0 on the loopback emulators driven by the pymunk world.

Wall-clock tests: generous timeouts, rates checked to +-20 %, never exact timing.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.agents.explorer import FrontierExplorer
from acslam_gym.envs.real.arcos import Command
from acslam_gym.envs.real.emulators import ArcosFaults, FakeLMS100, FakePioneer, LmsFaults
from acslam_gym.envs.real.env import ACSLAMRealSensorsEnv, make_real_env
from acslam_gym.envs.real.errors import ReadTimeout, ScanTimeout
from acslam_gym.envs.real.lms100 import LMS100Client, Scan
from acslam_gym.envs.real.sim_world import SimulatorWorld
from acslam_gym.envs.real.world import SquareRoomWorld
from acslam_gym.envs.slam_wrapper import SLAMObservation
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import acslam_gym  # noqa: F401  (registers the env ids)

MAP = "case1"
#: Generous for loaded test machines; the defaults (1 s / 2 s) suit a dedicated computer.
TIMEOUTS = {"sensor_timeout": 3.0, "connect_timeout": 5.0, "laser_ready_timeout": 5.0}
#: Device addresses for envs that never connect (loopback, nothing listens at port 1).
NOWHERE = {"robot_port": "socket://127.0.0.1:1", "laser_host": "127.0.0.1"}


@contextlib.contextmanager
def rig(robot_faults: ArcosFaults | None = None, laser_faults: LmsFaults | None = None,
        **laser_kw) -> Iterator[tuple[SimulatorWorld, FakePioneer, FakeLMS100]]:
    sim = SimulatorWorld(MAP, seed=0)
    with FakePioneer(sim, pty=False, faults=robot_faults) as robot, \
            FakeLMS100(sim, faults=laser_faults, noise_std_m=0.003, **laser_kw) as laser:
        yield sim, robot, laser


def env_args(sim: SimulatorWorld, robot: FakePioneer, laser: FakeLMS100, **kw) -> dict:
    host, port = laser.address
    args = dict(robot_port=robot.url, laser_host=host, laser_port=port,
                arena_size=sim.spec.size, start_pose=sim.spec.start_pose, **TIMEOUTS)
    args.update(kw)
    return args


def wait_for(cond, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def stop_after_last_motion(robot: FakePioneer) -> set[int]:
    """Command numbers the fake robot received after its last nonzero velocity command."""
    cmds = robot.commands()
    last = max((i for i, c in enumerate(cmds)
                if c.cmd in (Command.VEL, Command.RVEL) and c.arg not in (0, None)), default=-1)
    return {c.cmd for c in cmds[last + 1:] if c.cmd != Command.ENABLE or c.arg == 0}


def assert_stopped(robot: FakePioneer) -> None:
    assert wait_for(lambda: robot.stopped_after_motion() and not robot.motors_enabled)
    after = stop_after_last_motion(robot)
    assert Command.STOP in after and Command.ENABLE in after  # ENABLE 0: motors disabled


def drive(env: gym.Env, action, steps: int):
    obs = info = None
    for _ in range(steps):
        obs, _, _, _, info = env.step(np.asarray(action, dtype=np.float32))
    return obs, info


# ---------------------------------------------------------------------------------------------
# end to end


def test_explorer_drives_the_emulated_robot_end_to_end():
    with rig() as (sim, robot, laser):
        env = gym.make("ACSLAMExploreReal-v0", **env_args(sim, robot, laser))
        explorer = FrontierExplorer.for_env(env)
        start = np.array(sim.pose())
        steps, t_run = 0, 3.0
        try:
            obs, info = env.reset(seed=0)
            explorer.reset()
            assert "true_pose" not in info and env.observation_space.contains(obs)
            # the first step loads (or compiles) the explorer's and the SLAM layer's
            # kernels: the rate below is that of the steps after it
            obs, reward, terminated, truncated, info = env.step(explorer.act(obs))
            t0 = time.monotonic()
            while time.monotonic() - t0 < t_run and not explorer.done:
                obs, reward, terminated, truncated, info = env.step(explorer.act(obs))
                steps += 1
                assert env.observation_space.contains(obs)
                assert reward == 0.0 and not terminated and not truncated
                assert "true_pose" not in info and math.isnan(info["coverage"])
            elapsed = time.monotonic() - t0
            end = np.array(sim.pose())  # the truth as the last step ended, before the stop
        finally:
            env.close()
        assert_stopped(robot)
    # the robot moved: it turned towards its first goal or drove
    turned = abs(math.remainder(end[2] - start[2], 2 * math.pi))
    assert turned > 0.5 or np.hypot(*(end[:2] - start[:2])) > 0.05
    # odometry (SIPs, zeroed at reset) follows the true motion, in the start frame. The last
    # odometry is from a SIP up to one SIP period (0.1 s) plus scheduling delays older than
    # `end`: allow the distance the robot covers at its speed caps in 0.25 s.
    c, s = math.cos(start[2]), math.sin(start[2])
    d = end[:2] - start[:2]
    odo = info["odometry_pose"]
    assert odo[:2] == pytest.approx([c * d[0] + s * d[1], -s * d[0] + c * d[1]],
                                    abs=0.4 * 0.25 + 0.01)
    assert abs(math.remainder(odo[2] - (end[2] - start[2]), 2 * math.pi)) < 1.5 * 0.25 + 0.02
    # 10 steps/s nominal; scans at 50 Hz, SIPs at 10 Hz (+-20 %)
    assert steps >= 0.5 * elapsed / 0.1
    assert 40.0 <= info["scan_rate_hz"] <= 60.0, info["scan_rate_hz"]
    assert 8.0 <= info["sip_rate_hz"] <= 12.0, info["sip_rate_hz"]
    assert info["scans_received"] >= 0.8 * 50 * elapsed
    # SLAM ran on the real-robot observation: particles, a map, a sane estimate
    assert info["n_particles"] > 0 and info["n_est_landmarks"] >= 1
    assert np.hypot(*(info["est_pose"][:2] - end[:2])) < 0.15
    assert info["landmark_ids"].tolist() == [-1] * len(info["landmark_obs"])
    assert info["battery_v"] == pytest.approx(12.5) and info["laser_reconnects"] == 0


# ---------------------------------------------------------------------------------------------
# spaces


def test_spaces_are_those_of_the_simulated_envs():
    spec = SimulatorWorld(MAP).spec
    sim_sensors = gym.make("ACSLAMSensors-v0", map=MAP)
    sim_explore = gym.make("ACSLAMExplore-v0", map=MAP)
    raw = gym.make("ACSLAMExploreReal-v0", slam=False, **NOWHERE)  # nothing connects before reset
    real = gym.make("ACSLAMExploreReal-v0", arena_size=spec.size, start_pose=spec.start_pose,
                    **NOWHERE)
    assert isinstance(raw.unwrapped, ACSLAMRealSensorsEnv)
    assert any(isinstance(w, SLAMObservation) for w in _wrappers(real))
    assert raw.observation_space == sim_sensors.observation_space
    assert raw.action_space == sim_sensors.action_space
    assert real.observation_space == sim_explore.observation_space
    assert real.action_space == sim_explore.action_space
    # the explorer and the SLAM layer see the simulated env's configuration
    a, b = raw.unwrapped.world_config, sim_sensors.unwrapped.world_config
    assert np.array_equal(a.lidar.angles, b.lidar.angles) and a.lidar.max_range == 1.10
    assert (a.robot.v_max, a.robot.omega_max, a.dt) == (b.robot.v_max, b.robot.omega_max, b.dt)
    assert real.spec.nondeterministic and real.spec.max_episode_steps is None
    for e in (sim_sensors, sim_explore, raw, real):
        e.close()


def _wrappers(env: gym.Env) -> list[gym.Env]:
    out = []
    while isinstance(env, gym.Wrapper):
        out.append(env)
        env = env.env
    return out


def test_check_env_and_observations_within_the_spaces():
    with rig() as (sim, robot, laser):
        raw = gym.make("ACSLAMExploreReal-v0", slam=False, **env_args(sim, robot, laser))
        try:
            check_env(raw.unwrapped, skip_render_check=True)  # resets, steps, closes
        finally:
            raw.close()
        env = make_real_env(**env_args(sim, robot, laser))
        env.action_space.seed(0)
        try:
            obs, info = env.reset(seed=1)
            assert env.observation_space.contains(obs)
            for _ in range(5):
                obs, *_ , info = env.step(env.action_space.sample() * 0.3)
                assert env.observation_space.contains(obs)
                assert math.isnan(info["pose_error_m"]) and math.isnan(info["map_error_m"])
            with pytest.raises(ValueError, match="finite"):
                env.step(np.array([math.nan, 0.0]))  # bad actions stop the robot too
            with pytest.raises(ResetNeeded):
                env.step(np.zeros(2, dtype=np.float32))
        finally:
            env.close()
        assert_stopped(robot)


# ---------------------------------------------------------------------------------------------
# the scan as the env sees it (no devices)


def _lms_scan(ranges: np.ndarray, step_deg: float = 0.5) -> Scan:
    n = int(round(270.0 / step_deg)) + 1
    angles = np.deg2rad(-135.0 + step_deg * np.arange(n))
    return Scan(ranges=np.asarray(ranges, dtype=np.float64), angles=angles, scan_counter=0,
                telegram_counter=0, timestamp_us=0, transmission_us=0, frequency_hz=50.0,
                measurement_frequency_hz=36000.0)


def _circle_ranges(angles: np.ndarray, cx: float, cy: float, r: float) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    b = -(cx * c + cy * s)
    disc = b * b - (cx * cx + cy * cy - r * r)
    with np.errstate(invalid="ignore"):
        t = -b - np.sqrt(disc)
    return np.where(disc >= 0, t, np.nan)


def test_scan_resampling_no_echo_and_clipping():
    env = ACSLAMRealSensorsEnv(**NOWHERE)
    n = 541
    ranges = np.full(n, 5.0)  # far: beyond the env's 1.10 m
    ranges[270] = 0.5  # straight ahead
    ranges[90] = 0.7  # -90 deg: the first env beam
    ranges[91] = 0.01  # -89.5 deg: not an env beam
    ranges[450] = np.nan  # +90 deg: no echo
    scan = _lms_scan(ranges)
    idx = env.beam_index(scan)
    assert idx.tolist() == list(range(90, 451, 2))  # nearest LMS beams are exact here
    obs, raw, lms = env.process_scan(scan)
    assert obs.shape == (181,) and obs[90] == 0.5 and obs[0] == 0.7
    assert obs[180] == pytest.approx(1.10) and math.isnan(raw[180])  # NaN -> max_range
    assert np.all(obs[1:90] == pytest.approx(1.10)) and raw[1] == 5.0  # clipped, raw kept
    assert len(lms) == 0
    # 0.25 deg (25 Hz): every 4th beam
    idx4 = env.beam_index(_lms_scan(np.full(1081, 3.0), step_deg=0.25))
    assert idx4.tolist() == list(range(180, 901, 4))
    wide = ACSLAMRealSensorsEnv(**NOWHERE, fov=math.radians(300.0))
    with pytest.raises(ValueError, match="field of view"):
        wide.beam_index(scan)


def test_landmarks_are_extracted_and_moved_into_the_robot_frame():
    angles = np.deg2rad(-135.0 + 0.5 * np.arange(541))
    cx, cy, r = 0.8, 0.2, 0.06  # a post in the laser frame
    scan = _lms_scan(_circle_ranges(angles, cx, cy, r))  # NaN elsewhere: no echo
    env = ACSLAMRealSensorsEnv(**NOWHERE)
    _, _, lms = env.process_scan(scan)
    assert lms.shape == (1, 2)
    assert lms[0] == pytest.approx([math.hypot(cx, cy), math.atan2(cy, cx)], abs=0.01)
    mounted = ACSLAMRealSensorsEnv(**NOWHERE, laser_pose=(0.1, -0.05, math.pi / 2))
    _, _, lms2 = mounted.process_scan(scan)
    rx, ry = 0.1 - cy, -0.05 + cx  # rotate by 90 deg, then shift
    assert lms2[0] == pytest.approx([math.hypot(rx, ry), math.atan2(ry, rx)], abs=0.01)


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="v_max"):
        ACSLAMRealSensorsEnv(**NOWHERE, v_max=3.0)
    with pytest.raises(ValueError, match="laser_pose"):
        ACSLAMRealSensorsEnv(**NOWHERE, laser_pose=(0.0, 0.0))
    with pytest.raises(ValueError, match="render_mode"):
        ACSLAMRealSensorsEnv(**NOWHERE, render_mode="human")
    with pytest.raises(ValueError, match="laser_port"):
        ACSLAMRealSensorsEnv(**NOWHERE, laser_port=70000)
    env = ACSLAMRealSensorsEnv(**NOWHERE)
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2))
    env.close()  # closing an env that never connected is fine


# ---------------------------------------------------------------------------------------------
# the robot is stopped on every exit path


def test_close_stops_the_robot_and_disables_the_motors():
    with rig() as (sim, robot, laser):
        env = make_real_env(slam=False, **env_args(sim, robot, laser))
        env.reset(seed=0)
        drive(env, (0.5, 0.2), 5)
        assert wait_for(lambda: robot.vel_cmd == 200 and robot.motors_enabled)
        env.close()
        assert_stopped(robot)
        assert robot.vel_cmd == 0 and robot.rotvel_cmd == 0 and not robot.opened
        with pytest.raises(ResetNeeded):
            env.step(np.zeros(2))


@pytest.mark.parametrize("fault", ["laser_disconnect", "robot_silent"])
def test_a_device_failure_in_step_stops_the_robot(fault):
    if fault == "laser_disconnect":  # the laser drops the link; no reconnect allowed
        faults = {"laser_faults": LmsFaults(disconnect_after_scans=30)}
        kw = {"laser_reconnects": 0}
        error: type[Exception] = ScanTimeout
    else:  # the robot stops sending SIPs (link up): no fresh SIP within the sensor timeout
        faults = {"robot_faults": ArcosFaults(stop_sips_after=8)}
        kw = {"sensor_timeout": 0.6}
        error = ReadTimeout
    with rig(**faults) as (sim, robot, laser):
        env = make_real_env(**env_args(sim, robot, laser, **kw))
        try:
            env.reset(seed=0)
            with pytest.raises(error):
                drive(env, (0.3, 0.0), 100)
            assert_stopped(robot)
            assert env.unwrapped.stop_events == 1
            with pytest.raises(ResetNeeded):
                env.step(np.zeros(2))
        finally:
            env.close()
        assert_stopped(robot)


@pytest.mark.parametrize("fault", ["disconnect", "stall"])
def test_late_or_lost_scans_halt_the_robot_until_the_laser_is_back(fault):
    if fault == "disconnect":  # the link drops once: one reconnect within the budget
        faults = LmsFaults(disconnect_after_scans=30)
    else:  # the stream pauses for 1 s: longer than halt_timeout, shorter than sensor_timeout
        faults = LmsFaults(stall_after_scans=30, stall_s=1.0)
    with rig(laser_faults=faults) as (sim, robot, laser):
        env = make_real_env(slam=False, **env_args(sim, robot, laser, laser_reconnects=2,
                                                   laser_backoff=0.1, halt_timeout=0.3))
        try:
            env.reset(seed=0)
            _, info = drive(env, (0.3, 0.0), 15)  # 30 scans in, the fault strikes once
            assert info["laser_reconnects"] == (1 if fault == "disconnect" else 0)
            assert laser.connections == (2 if fault == "disconnect" else 1)
            assert info["halts"] >= 1
            vel = [c.arg for c in robot.commands() if c.cmd in (Command.VEL, Command.STOP)]
            first = vel.index(120)  # the first motion command (0.3 * 0.4 m/s)
            assert 0 in vel[first:], "the robot was not halted while the laser was silent"
            assert vel[-1] == 120  # ... and drove on afterwards
            assert env.unwrapped.stop_events == 0
        finally:
            env.close()
        assert_stopped(robot)


def test_lms_client_bounded_wait_and_stall_hook():
    faults = LmsFaults(stall_after_scans=5, stall_s=None)  # silent until a new connection
    with FakeLMS100(SquareRoomWorld(), faults=faults) as laser:
        stalls: list[str] = []
        with LMS100Client(*laser.address, max_reconnects=1, backoff_initial=0.05,
                          on_stall=stalls.append) as lms:
            got = 0
            with pytest.raises(ScanTimeout):
                for _ in range(10):
                    lms.read_scan(timeout=0.5, recover=False)
                    got += 1
            assert 1 <= got <= 5 and stalls == [] and lms.reconnects == 0
            assert lms.read_scan(timeout=0.3).num_points == 541  # recovers by reconnecting
            assert len(stalls) == 1 and lms.reconnects == 1


def test_keyboard_interrupt_inside_step_stops_the_robot():
    with rig() as (sim, robot, laser):
        env = make_real_env(**env_args(sim, robot, laser))
        try:
            env.reset(seed=0)
            drive(env, (0.4, 0.0), 3)
            lms = env.unwrapped.laser

            def ctrl_c(timeout=None, **kw):
                raise KeyboardInterrupt  # Ctrl-C while the env waits for a scan

            lms.read_scan = ctrl_c
            with pytest.raises(KeyboardInterrupt):
                env.step(np.array([0.4, 0.0], dtype=np.float32))
            assert_stopped(robot)
            assert env.unwrapped.stop_events == 1
        finally:
            env.close()
