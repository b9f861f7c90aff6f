"""Real-robot backend: Pioneer 3-DX (ARCOS, serial/TCP) and SICK LMS100 (SOPAS, TCP).

* :mod:`envs.real.errors`    -- exception hierarchy (``RealRobotError`` and subclasses)
* :mod:`envs.real.arcos`     -- ARCOS packets, SIP parsing, :class:`ArcosClient`
* :mod:`envs.real.sopas`     -- CoLa-A / CoLa-B framing, value coding, streaming buffers
* :mod:`envs.real.lms100`    -- ``LMDscandata`` decoding, :class:`LMS100Client`
* :mod:`envs.real.world`     -- the world protocol the emulators drive, a default square room
* :mod:`envs.real.emulators` -- loopback fake LMS100 and fake Pioneer with fault injection

pyserial (extra ``real``) is only imported when an :class:`ArcosClient` connects.
"""

from .arcos import SIP, ArcosClient
from .errors import (
    ConnectionLost,
    DeviceError,
    DeviceNotReady,
    HandshakeError,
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
    "DeviceError",
    "DeviceNotReady",
    "HandshakeError",
    "LMS100Client",
    "ProtocolError",
    "ReadTimeout",
    "RealRobotError",
    "Scan",
    "ScanTimeout",
    "decode_scandata",
]
