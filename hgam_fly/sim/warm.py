"""``python -m hgam_fly.sim.warm [AIRFRAME [PROFILE WORLD]]``: the vehicles' autopilot compiled into
numba's disk cache, then the agents' safety filter for that mission if nobody has started on it.

On the first run after an install, :func:`hgam_fly.sim.team.fly_mission` starts this beside itself
so that the work is spread over the cores: this process generates the MAVLink dialect and compiles
the vehicles' autopilot (the simulator waits for both before it builds its fleet and endpoints),
the runner's own process compiles the mission world's kernels and the vehicles' dynamics
(:func:`warm_dynamics`), and the agents' fork server (:mod:`hgam_fly.agent.preload`) the agents'
(their encoders, steering and policy). The three loads are about even on a 2-core machine. The
safety filter and the CUAV's encoder go to whichever process is free first
(:func:`hgam_fly.compiling.compiling_once`).
"""

from __future__ import annotations

import sys

import numpy as np

from hgam_fly.compiling import cached, collector_paused, compiling_once
from hgam_fly.dynamics.airframe import load_airframe, load_world_scale
from hgam_fly.dynamics.multirotor import MultirotorBodies
from hgam_fly.link.dialect import load_dialect
from hgam_fly.link.px4 import ARM_DISARM_FORCE, MAV_CMD_COMPONENT_ARM_DISARM
from hgam_fly.sim.fleet import Fleet


def warm(airframe: str = "sih-quad", profile: str | None = None, world: str = "paper") -> None:
    """The MAVLink dialect generated (about a second, once), then a one-vehicle fleet built and
    armed: that compiles (or loads) the autopilot's kernels; then, given a ``profile``, the
    agents' safety filter (:func:`warm_safety`)."""
    load_dialect()
    with collector_paused():
        fleet = Fleet(1, airframe=airframe)
        fleet.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM, (1.0, float(ARM_DISARM_FORCE), 0.0, 0.0, 0.0, 0.0, 0.0))
        if profile is not None:
            warm_safety(profile, world, airframe)


def warm_safety(profile: str, world: str = "paper", airframe: str = "sih-quad") -> None:
    """The agents' safety filter for missions of ``profile`` in ``world`` compiled into the cache,
    unless it is there or another process is compiling it: the fork server, which needs it
    loaded, waits for whoever does."""
    if cached("hgam_fly.safety.cbf", "_fill_rows"):
        return
    from hgam_fly.profile import load_profile
    from hgam_fly.safety.cbf import mission_safety_params, warm_up

    with compiling_once("safety-filter", wait=False) as ours:
        if ours and not cached("hgam_fly.safety.cbf", "_fill_rows"):
            scale = load_world_scale(world)
            acc_hor = float(load_airframe(airframe).autopilot.MPC_ACC_HOR)
            warm_up(mission_safety_params(load_profile(profile), scale.unit_m, scale.step_s, acc_hor))


def warm_dynamics(airframe: str = "sih-quad") -> None:
    """One physics step of one multirotor: that compiles (or loads) the dynamics' kernel, which
    the team runner compiles itself while this module's process compiles the autopilot."""
    MultirotorBodies(load_airframe(airframe), 1).advance(np.zeros(1, np.int64), 1, 0.004)


if __name__ == "__main__":
    warm(*sys.argv[1:4])
