"""Real-robot backend: Pioneer 3-DX (ARCOS, serial/TCP) and SICK LMS100 (SOPAS, TCP).

* :mod:`acslam_gym.envs.real.errors`    -- exception hierarchy (``RealRobotError`` and subclasses)
* :mod:`acslam_gym.envs.real.arcos`     -- ARCOS packets, SIP parsing, :class:`ArcosClient`
* :mod:`acslam_gym.envs.real.sopas`     -- CoLa-A / CoLa-B framing, value coding, streaming buffers
* :mod:`acslam_gym.envs.real.lms100`    -- ``LMDscandata`` decoding, :class:`LMS100Client`
* :mod:`acslam_gym.envs.real.world`     -- the world protocol the emulators drive, a default
  square room
* :mod:`acslam_gym.envs.real.emulators` -- loopback fake LMS100 and fake Pioneer with fault
  injection
* :mod:`acslam_gym.envs.real.sim_world` -- :class:`SimulatorWorld`: the emulators' world on the
  pymunk
  simulator (walls stop the fake robot, the fake laser scans the same map)
* :mod:`acslam_gym.envs.real.emulation` -- :class:`Emulation`: the loopback rig (world + fake
  robot + fake laser) of ``emulate=True`` and ``acslam real --emulate``
* :mod:`acslam_gym.envs.real.env`       -- ``ACSLAMExploreReal-v0`` (:func:`make_real_env`,
  :class:`ACSLAMRealSensorsEnv`); imported on demand (it needs gymnasium and the SLAM layer)

pyserial (extra ``real``) is only imported when an :class:`ArcosClient` connects.
"""

from .arcos import SIP, ArcosClient
from .errors import (
    ConnectionLost,
    ConnectionRefused,
    ConnectTimeout,
    DeviceError,
    DeviceNotReady,
    DeviceUnreachable,
    HandshakeError,
    HostNotFound,
    HostUnreachable,
    NoAnswer,
    NotASerialPort,
    OdometryError,
    PortBusy,
    PortNotFound,
    PortPermissionDenied,
    ProtocolError,
    ReadTimeout,
    RealRobotError,
    ScanTimeout,
)
from .lms100 import LMS100Client, Scan, decode_scandata

__all__ = [
    "SIP",
    "ArcosClient",
    "ConnectionLost",
    "ConnectionRefused",
    "ConnectTimeout",
    "DeviceError",
    "DeviceNotReady",
    "DeviceUnreachable",
    "HandshakeError",
    "HostNotFound",
    "HostUnreachable",
    "LMS100Client",
    "NoAnswer",
    "NotASerialPort",
    "OdometryError",
    "PortBusy",
    "PortNotFound",
    "PortPermissionDenied",
    "ProtocolError",
    "ReadTimeout",
    "RealRobotError",
    "Scan",
    "ScanTimeout",
    "decode_scandata",
]
