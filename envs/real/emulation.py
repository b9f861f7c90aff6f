"""The loopback rig: a pymunk world with a fake Pioneer (ARCOS over TCP) and a fake LMS100
(SOPAS over TCP) on 127.0.0.1, which ``gym.make("ACSLAMExploreReal-v0", emulate=True)`` and
``acslam real --emulate`` drive instead of the hardware. Nothing leaves the machine."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

from acslam_gym.maps import DEFAULT_MAP, MapSpec
from acslam_gym.world import WorldConfig

from .emulators import FakeLMS100, FakePioneer
from .sim_world import SimulatorWorld

__all__ = ["EMULATED_RANGE_NOISE", "Emulation"]

log = logging.getLogger(__name__)

#: Range noise (m, standard deviation) of the emulated laser: the paper's 1e-5 m^2.
EMULATED_RANGE_NOISE = math.sqrt(1e-5)


@dataclass
class Emulation:
    """The world and the two fake devices (started by :meth:`start`, stopped by
    :meth:`stop`). ``robot.url`` is the robot's ``socket://`` URL, ``laser.address`` the
    laser's ``(host, port)``."""

    world: SimulatorWorld
    robot: FakePioneer
    laser: FakeLMS100

    @classmethod
    def start(cls, map: str | Path | MapSpec | SimulatorWorld = DEFAULT_MAP,
              dialect: str = "cola-a", seed: int = 0,
              range_noise_m: float = EMULATED_RANGE_NOISE) -> Emulation:
        """Build the world of ``map`` (or take the given :class:`SimulatorWorld`) and start
        both fake devices on loopback ports."""
        world = map if isinstance(map, SimulatorWorld) else SimulatorWorld(
            map, WorldConfig(), seed=seed)
        robot = FakePioneer(world, pty=False, seed=seed).start()
        try:
            laser = FakeLMS100(world, dialect=dialect, seed=seed,
                               noise_std_m=range_noise_m).start()
        except BaseException:
            robot.stop()
            raise
        log.info("emulating map %r: robot %s, laser %s:%d (%s)", world.spec.name, robot.url,
                 *laser.address, dialect)
        return cls(world, robot, laser)

    def stop(self) -> None:
        """Stop both fake devices."""
        self.robot.stop()
        self.laser.stop()
