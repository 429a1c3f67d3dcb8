"""``python -m hgam_fly.sim.warm [AIRFRAME]``: compile the vehicles' kernels into numba's disk cache.

On the first run after an install, :func:`hgam_fly.sim.team.fly_mission` starts this beside itself
so that the compile work is spread over the cores: this process compiles the vehicles' kernels
(the simulator waits for them before it builds its fleet), the runner's own process the mission
world's, and the agents' fork server (:mod:`hgam_fly.agent.preload`) the agents' (their encoders,
policy and safety filter). The three loads are about even on a 2-core machine.
"""

from __future__ import annotations

import sys

from hgam_fly.compiling import collector_paused
from hgam_fly.link.px4 import ARM_DISARM_FORCE, MAV_CMD_COMPONENT_ARM_DISARM
from hgam_fly.sim.fleet import Fleet


def warm(airframe: str = "sih-quad") -> None:
    """A one-vehicle fleet stepped and armed: that compiles (or loads) the kernels of a fleet's
    start-up and flight."""
    with collector_paused():
        fleet = Fleet(1, airframe=airframe)
        fleet.step(0.02)
        fleet.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM, (1.0, float(ARM_DISARM_FORCE), 0.0, 0.0, 0.0, 0.0, 0.0))
        fleet.step(0.02)


if __name__ == "__main__":
    warm(*sys.argv[1:2])
