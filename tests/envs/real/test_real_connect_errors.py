"""No hidden hardware default, and connection failures that say which device did not answer
and why. Only loopback addresses, nonexistent paths and local files are used."""

from __future__ import annotations

import errno
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import serial
from acslam_gym.envs.real.arcos import ArcosClient
from acslam_gym.envs.real.env import ACSLAMRealSensorsEnv
from acslam_gym.envs.real.errors import (
    ConnectionLost,
    ConnectionRefused,
    ConnectTimeout,
    DeviceUnreachable,
    HandshakeError,
    HostNotFound,
    HostUnreachable,
    NoAnswer,
    NotASerialPort,
    PortBusy,
    PortNotFound,
    PortPermissionDenied,
    connect_error,
)
from acslam_gym.envs.real.lms100 import LMS100Client

import acslam_gym  # noqa: F401  (registers the env ids)

ROOT = Path(__file__).resolve().parents[3]


def _closed_port() -> int:
    """A loopback TCP port with nothing listening (bound, then released)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


# ----------------------------------------------------------------- no hidden default
def test_real_env_refuses_without_a_port_or_host():
    with pytest.raises(ValueError, match=r"needs robot_port and laser_host.*emulate=True"):
        gym.make("ACSLAMExploreReal-v0")
    with pytest.raises(ValueError, match=r"needs laser_host"):
        ACSLAMRealSensorsEnv(robot_port="socket://127.0.0.1:1")
    with pytest.raises(ValueError, match=r"needs robot_port\b"):
        ACSLAMRealSensorsEnv(laser_host="127.0.0.1")
    with pytest.raises(ValueError, match="leave out robot_port"):
        ACSLAMRealSensorsEnv(robot_port="socket://127.0.0.1:1", emulate=True)
    with pytest.raises(ValueError, match="emulate_map"):
        ACSLAMRealSensorsEnv(robot_port="socket://127.0.0.1:1", laser_host="127.0.0.1",
                             emulate_map="sparse")


def test_emulate_true_runs_on_loopback_emulators_and_stops_them():
    env = gym.make("ACSLAMExploreReal-v0", emulate=True, emulate_map="small_room",
                   laser_ready_timeout=5.0, sensor_timeout=3.0)
    base = env.unwrapped
    assert base.emulation is None  # nothing starts before reset
    assert base.map_spec.size == acslam_gym.maps.get_map("small_room").size
    try:
        obs, info = env.reset(seed=0)
        rig = base.emulation
        assert rig is not None and base.robot_port == rig.robot.url
        robot_tcp = int(rig.robot.url.rsplit(":", 1)[1])
        assert base.robot_port.startswith("socket://127.0.0.1:")
        assert base.laser_host == "127.0.0.1"
        for _ in range(3):
            obs, *_ = env.step(np.array([0.3, 0.0], np.float32))
        assert obs["scan"].shape == (181,)
        env.reset(seed=1)  # reconnects to the same emulators
        assert base.emulation is rig
    finally:
        env.close()
    assert base.emulation is None
    with socket.socket() as s:  # the fake robot's port is closed again
        s.settimeout(1.0)
        assert s.connect_ex(("127.0.0.1", robot_tcp)) != 0


# ----------------------------------------------------------------- each failure reason
def test_robot_port_that_does_not_exist(tmp_path):
    port = str(tmp_path / "ttyUSB9")
    with pytest.raises(PortNotFound) as exc:
        ArcosClient(port, timeout=0.5).connect()
    e = exc.value
    assert isinstance(e, DeviceUnreachable) and isinstance(e, ConnectionLost)
    assert e.device.startswith("robot") and e.address == port
    assert f"robot (Pioneer 3-DX, ARCOS) at {port!r} did not answer: no such port" in str(e)


def test_robot_port_without_permission(tmp_path):
    path = tmp_path / "ttyS_locked"
    path.write_bytes(b"")
    path.chmod(0)
    try:
        expected = NotASerialPort if os.geteuid() == 0 else PortPermissionDenied
        with pytest.raises(expected) as exc:  # root may open it, and finds no tty
            ArcosClient(str(path), timeout=0.5).connect()
    finally:
        path.chmod(0o600)
    reason = "not a serial port" if expected is NotASerialPort else "permission denied"
    assert f"did not answer: {reason}" in str(exc.value)
    # what pyserial raises for EACCES on a real device node
    sx = serial.SerialException(errno.EACCES, "could not open port /dev/ttyUSB0: [Errno 13] "
                                              "Permission denied: '/dev/ttyUSB0'")
    e = connect_error("robot (Pioneer 3-DX, ARCOS)", "/dev/ttyUSB0", sx)
    assert isinstance(e, PortPermissionDenied)
    assert "permission denied" in str(e) and "dialout" in str(e)


def test_robot_path_that_is_not_a_serial_device(tmp_path):
    path = tmp_path / "notatty"
    path.write_text("plain file")
    with pytest.raises(NotASerialPort, match="not a serial port"):
        ArcosClient(str(path), timeout=0.5).connect()


def test_robot_tcp_port_refused():
    url = f"socket://127.0.0.1:{_closed_port()}"
    with pytest.raises(ConnectionRefused) as exc:
        ArcosClient(url, timeout=0.5).connect()
    assert f"robot (Pioneer 3-DX, ARCOS) at {url!r} did not answer: connection refused" in str(
        exc.value)


def test_robot_that_accepts_but_never_answers_the_handshake():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    url = f"socket://127.0.0.1:{srv.getsockname()[1]}"
    try:
        with pytest.raises(HandshakeError, match=r"did not answer the handshake \(timeout"):
            ArcosClient(url, timeout=0.2, sync_attempts=2).connect()
    finally:
        srv.close()


def test_laser_port_refused():
    port = _closed_port()
    with pytest.raises(ConnectionRefused) as exc:
        LMS100Client("127.0.0.1", port, timeout=0.5, auto_reconnect=False).connect()
    e = exc.value
    assert e.device.startswith("laser") and e.address == f"127.0.0.1:{port}"
    assert "laser (SICK LMS100, SOPAS) at" in str(e) and "connection refused" in str(e)
    assert "2111" in str(e)  # the hint names the usual ports


def test_laser_that_accepts_but_never_answers():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    lms = LMS100Client("127.0.0.1", port, timeout=0.3, auto_reconnect=False)
    try:
        with pytest.raises(NoAnswer, match=r"laser \(SICK LMS100\) at 127.0.0.1:\d+ did not "
                                           r"answer .* \(timeout\)"):
            lms.start()
    finally:
        lms.close()
        srv.close()


@pytest.mark.parametrize("exc, cls, reason", [
    (TimeoutError("timed out"), ConnectTimeout, "timeout"),
    (socket.gaierror(socket.EAI_NONAME, "Name or service not known"), HostNotFound,
     "unknown host"),
    (OSError(errno.EHOSTUNREACH, "No route to host"), HostUnreachable, "host unreachable"),
    (OSError(errno.ENETUNREACH, "Network is unreachable"), HostUnreachable, "host unreachable"),
    (serial.SerialException(errno.EBUSY, "could not open port: [Errno 16] Device or resource "
                                         "busy"), PortBusy, "port busy"),
    (ConnectionRefusedError(errno.ECONNREFUSED, "Connection refused"), ConnectionRefused,
     "connection refused"),
    (OSError(errno.EIO, "Input/output error"), DeviceUnreachable, "cannot connect"),
])
def test_each_failure_reason_has_its_class_and_message(exc, cls, reason):
    e = connect_error("laser (SICK LMS100, SOPAS)", "lms.local:2111", exc)
    assert type(e) is cls
    assert str(e).startswith(f"laser (SICK LMS100, SOPAS) at 'lms.local:2111' did not answer: "
                             f"{reason}")


def test_pyserial_socket_errors_are_classified_through_their_context():
    try:
        try:
            raise TimeoutError("timed out")
        except TimeoutError as inner:
            raise serial.SerialException(f"Could not open port socket://x:1: {inner}")  # noqa: B904
    except serial.SerialException as outer:
        e = connect_error("robot (Pioneer 3-DX, ARCOS)", "socket://x:1", outer)
    assert isinstance(e, ConnectTimeout) and "timed out" in str(e)


# ----------------------------------------------------------------- the command
def _real(tmp_path: Path, *argv: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "acslam_gym.scripts.real",
                           "--out", str(tmp_path / "out"), *argv],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def test_real_command_needs_a_port_and_host_or_emulate(tmp_path):
    p = _real(tmp_path)
    assert p.returncode == 2 and "--robot-port and --laser-host" in p.stderr
    assert "Traceback" not in p.stderr
    p = _real(tmp_path, "--emulate", "--laser-host", "127.0.0.1")
    assert p.returncode == 2 and "--emulate" in p.stderr


def test_real_command_reports_the_device_and_writes_no_picture(tmp_path):
    port = _closed_port()
    p = _real(tmp_path, "--robot-port", str(tmp_path / "ttyUSB7"), "--laser-host", "127.0.0.1",
              "--laser-port", str(port))
    assert p.returncode == 1, p.stderr[-2000:]
    out = tmp_path / "out"
    s = json.loads((out / "summary.json").read_text())
    assert s["stop_reason"] == "error" and s["steps"] == 0
    # the laser is connected first: it is the one named
    assert s["error"].startswith("ConnectionRefused: laser (SICK LMS100, SOPAS) at "
                                 f"'127.0.0.1:{port}' did not answer: connection refused")
    assert not (out / "final.png").exists() and s["files"] == ["summary.json"]
