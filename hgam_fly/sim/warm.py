"""``python -m hgam_fly.sim.warm [AIRFRAME]``: the vehicles' autopilot compiled into numba's disk cache.

On the first run after an install, :func:`hgam_fly.sim.team.fly_mission` starts this beside itself
so that the work is spread over the cores: this process generates the MAVLink dialect and compiles
the vehicles' autopilot (the simulator waits for both before it builds its fleet and endpoints),
the runner's own process compiles the mission world's kernels and the vehicles' dynamics
(:func:`warm_dynamics`), and the agents' fork server (:mod:`hgam_fly.agent.preload`) the agents'
(their encoders, steering, policy and safety filter). The three loads are about even on a 2-core machine.
"""

from __future__ import annotations

import sys

import numpy as np

from hgam_fly.compiling import collector_paused
from hgam_fly.dynamics.airframe import load_airframe
from hgam_fly.dynamics.multirotor import MultirotorBodies
from hgam_fly.link.dialect import load_dialect
from hgam_fly.link.px4 import ARM_DISARM_FORCE, MAV_CMD_COMPONENT_ARM_DISARM
from hgam_fly.sim.fleet import Fleet


def warm(airframe: str = "sih-quad") -> None:
    """The MAVLink dialect generated (about a second, once), then a one-vehicle fleet built and
    armed: that compiles (or loads) the autopilot's kernels."""
    load_dialect()
    with collector_paused():
        fleet = Fleet(1, airframe=airframe)
        fleet.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM, (1.0, float(ARM_DISARM_FORCE), 0.0, 0.0, 0.0, 0.0, 0.0))


def warm_dynamics(airframe: str = "sih-quad") -> None:
    """One physics step of one multirotor: that compiles (or loads) the dynamics' kernel, which
    the team runner compiles itself while this module's process compiles the autopilot."""
    MultirotorBodies(load_airframe(airframe), 1).advance(np.zeros(1, np.int64), 1, 0.004)


if __name__ == "__main__":
    warm(*sys.argv[1:2])
