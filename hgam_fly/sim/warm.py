"""``python -m hgam_fly.sim.warm [AIRFRAME]``: compile the agents' safety filter and the vehicles'
kernels into numba's disk cache.

On the first run after an install, :func:`hgam_fly.sim.team.fly_mission` starts this beside itself
while it compiles the mission world's kernels and the agents' fork server compiles theirs, so that
the work is spread over the cores: the safety filter first (the fork server reaches it last and
then loads it from the cache), then the vehicles (the simulator waits for them before it builds
its fleet).
"""

from __future__ import annotations

import sys

from hgam_fly.dynamics.airframe import load_airframe, load_world_scale
from hgam_fly.link.px4 import ARM_DISARM_FORCE, MAV_CMD_COMPONENT_ARM_DISARM
from hgam_fly.profile import load_profile
from hgam_fly.safety.cbf import mission_safety_params, warm_up
from hgam_fly.sim.fleet import Fleet


def warm(airframe: str = "sih-quad", profile: str = "paper-2m1c", world: str = "paper") -> None:
    """The safety filter a flying agent builds, then a one-vehicle fleet stepped and armed: that
    compiles (or loads) the kernels of an agent's filter and of a fleet's start-up."""
    scale = load_world_scale(world)
    frame = load_airframe(airframe)
    warm_up(mission_safety_params(load_profile(profile), float(scale.unit_m), float(scale.step_s),
                                  float(frame.autopilot.MPC_ACC_HOR)))
    fleet = Fleet(1, airframe=airframe)
    fleet.step(0.02)
    fleet.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM, (1.0, float(ARM_DISARM_FORCE), 0.0, 0.0, 0.0, 0.0, 0.0))
    fleet.step(0.02)


if __name__ == "__main__":
    warm(*sys.argv[1:2])
