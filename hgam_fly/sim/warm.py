"""``python -m hgam_fly.sim.warm --vehicles N --profile P ...``: what a first mission run compiles
beside the runner's own process, into numba's disk cache.

On the first run after an install, :func:`hgam_fly.sim.team.fly_mission` starts this beside itself
so that the work is spread over the cores (:func:`plan` says whether there is any):

- this process generates the MAVLink dialect, then compiles the policy's actor forward and the
  agents' safety filter, and the autopilot for a fleet large enough to run it compiled
  (:func:`hgam_fly.sim.autopilot.kernels`);
- the runner's own process compiles the mission world's kernels and the vehicles' dynamics
  (:func:`warm_dynamics`), then the CUAV's encoder if nobody has started on it;
- the agents' fork server (:mod:`hgam_fly.agent.preload`) compiles the encoders and the steering,
  and loads the rest.

The three loads are about even on a 2-core machine. A kernel two of them need is compiled by
whichever gets there first (:func:`hgam_fly.compiling.compiling_once`); the other loads it.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from hgam_fly.compiling import cached, collector_paused, compiling_once
from hgam_fly.dynamics.airframe import load_airframe, load_world_scale
from hgam_fly.dynamics.multirotor import MultirotorBodies
from hgam_fly.link.dialect import generated, load_dialect
from hgam_fly.link.px4 import ARM_DISARM_FORCE, MAV_CMD_COMPONENT_ARM_DISARM
from hgam_fly.sim import autopilot
from hgam_fly.sim.fleet import Fleet


@dataclass(frozen=True)
class WarmPlan:
    """What a first run still has to prepare (each False once done: a warm cache is all False)."""
    dialect: bool       # the MAVLink dialect is not generated yet
    autopilot: bool     # the fleet runs the autopilot compiled, and it is not in the cache
    actor: bool         # the policy's actor forward is not in the cache (learned policies only)
    safety: bool        # the agents fly with the safety filter, and it is not in the cache

    @property
    def any(self) -> bool:
        return self.dialect or self.autopilot or self.actor or self.safety


def plan(n_vehicles: int, policy: str, safety: bool) -> WarmPlan:
    """What the warm-up process would do for a run of ``n_vehicles`` flying ``policy``."""
    return WarmPlan(
        dialect=not generated(),
        autopilot=autopilot.kernels(n_vehicles) is autopilot.COMPILED and not cached(
            "hgam_fly.sim.autopilot", "autopilot_tick"),
        actor=policy not in _BASELINES and not any(cached("hgam_fly.runtime.numpy_actor", kernel)
                                                   for kernel in ("_hgam_one", "_set_one")),
        safety=safety and not cached("hgam_fly.safety.cbf", "_fill_rows"))


# policies with no actor forward to compile (their kernels: the steering, compiled by the fork server)
_BASELINES = ("greedy", "greedy-cover", "random", "planner", "planner-replan")


def warm(n_vehicles: int = 1, airframe: str = "sih-quad", profile: str = "paper-2m1c", world: str = "paper",
         policy: str = "greedy", safety: bool = True) -> None:
    """The MAVLink dialect generated (about a second, once); then what :func:`plan` names:
    the autopilot (a fleet of ``n_vehicles`` built and armed), ``policy``'s actor forward
    (:func:`warm_actor`) and the safety filter (:func:`warm_safety`)."""
    todo = plan(n_vehicles, policy, safety)
    load_dialect()
    with collector_paused():
        if todo.autopilot:
            fleet = Fleet(n_vehicles, airframe=airframe)
            fleet.command_long(0, MAV_CMD_COMPONENT_ARM_DISARM, (1.0, float(ARM_DISARM_FORCE), 0.0, 0.0, 0.0, 0.0, 0.0))
        if todo.actor:
            warm_actor(policy, profile, world)
        if todo.safety:
            warm_safety(profile, world, airframe)


def warm_actor(policy: str, profile: str, world: str = "paper") -> None:
    """``policy``'s actor forward for a MUAV of ``profile``, compiled into the cache unless another
    process is at it (the fork server then waits for it, and loads it)."""
    from hgam_fly.agent.perception import Perception
    from hgam_fly.agent.policy import load_agent_policy
    from hgam_fly.profile import load_profile

    with compiling_once("actor", wait=False) as ours:
        if ours:
            prof = load_profile(profile)
            per = Perception(prof, 0, load_world_scale(world))
            try:
                actor = load_agent_policy(policy, prof, 0)
            except Exception:       # not a policy an agent flies: the agents say why, this only warms up
                return
            actor.act(per.obs.copy(), per.graph.copy(), per.graph_mask.copy())


def warm_safety(profile: str, world: str = "paper", airframe: str = "sih-quad") -> None:
    """The agents' safety filter for missions of ``profile`` in ``world``, compiled into the cache,
    unless it is there already or another process is compiling it: only the agents' fork server
    needs it loaded, and it waits for whoever compiles it."""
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
    """One physics step of one multirotor: that compiles (or loads) the dynamics' kernel (the
    team runner's own process does, while the warm-up process compiles the rest)."""
    MultirotorBodies(load_airframe(airframe), 1).advance(np.zeros(1, np.int64), 1, 0.004)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m hgam_fly.sim.warm", description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=1)
    ap.add_argument("--airframe", default="sih-quad")
    ap.add_argument("--profile", default="paper-2m1c")
    ap.add_argument("--world", default="paper")
    ap.add_argument("--policy", default="greedy")
    ap.add_argument("--no-safety", action="store_true")
    args = ap.parse_args(argv)
    warm(args.vehicles, args.airframe, args.profile, args.world, args.policy, not args.no_safety)


if __name__ == "__main__":
    main()
