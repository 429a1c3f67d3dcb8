"""The kernels of a first run that either of its two compiling processes may compile.

On the first run after an install (an empty numba cache) a mission's kernels compile in two
processes, one per core: the team runner (:func:`hgam_fly.sim.team.fly_mission`) compiles the
mission world's rules and the vehicles' autopilot, the agents' fork server
(:mod:`hgam_fly.agent.preload`) the MUAV's encoder, steering, the HGAM forward and the shield.
The kernels named in :data:`SHARED` are needed by one of them only, but either can compile them:
each process, its own work done, takes the next one nobody has started (:func:`compile_shared`,
largest first), and a process that needs one waits for whoever compiles it and then loads it from
the cache (:func:`need`). With a warm cache every step is a cache lookup.

    compile_shared("paper-2m1c", "paper", "sih-quad")      # what is left, shared out
    need("dynamics", "paper-2m1c", "paper", "sih-quad")    # ... and loaded where it is used
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hgam_fly.compiling import cached, compiling_once
from hgam_fly.dynamics.airframe import load_airframe, load_world_scale
from hgam_fly.profile import load_profile


def _dynamics(profile: str, world: str, airframe: str) -> None:
    """One physics step of one multirotor (the simulator's vehicles)."""
    from hgam_fly.dynamics.multirotor import MultirotorBodies

    MultirotorBodies(load_airframe(airframe), 1).advance(np.zeros(1, np.int64), 1, 0.004)


def _safety_filter(profile: str, world: str, airframe: str) -> None:
    """The agents' safety filter, with mates in view and a command to certify."""
    from hgam_fly.safety.cbf import mission_safety_params, warm_up

    scale = load_world_scale(world)
    acc_hor = float(load_airframe(airframe).autopilot.MPC_ACC_HOR)
    warm_up(mission_safety_params(load_profile(profile), scale.unit_m, scale.step_s, acc_hor))


def _dialect(profile: str, world: str, airframe: str) -> None:
    """The MAVLink dialect generated from its XML and compiled (both ends speak it)."""
    from hgam_fly.link.dialect import load_dialect

    load_dialect()


def _cuav_encoder(profile: str, world: str, airframe: str) -> None:
    """The CUAV's observation encoder (its team block), as its agent's perception runs it."""
    from hgam_fly.agent.perception import Perception

    p = load_profile(profile)
    if p.team.cuavs:
        Perception(p, p.team.muavs, load_world_scale(world)).observe()


# name (the compiling_once lock) -> (module, kernel that shows it is cached, the warm-up); largest
# first. The CUAV's encoder shares its lock with the MUAV's, whose helpers it loads. The MAVLink
# dialect is no kernel but as slow to make (~1 s): generated, and its ~2 MB of Python compiled.
SHARED: dict[str, tuple[str, str, Callable[[str, str, str], None]]] = {
    "dynamics": ("hgam_fly.dynamics.multirotor", "_advance", _dynamics),
    "safety-filter": ("hgam_fly.safety.cbf", "_fill_rows", _safety_filter),
    "dialect": ("", "", _dialect),
    "encoders": ("hgam_fly.world.observation", "encode_cuav", _cuav_encoder),
}


def compile_shared(profile: str, world: str = "paper", airframe: str = "sih-quad",
                   skip: tuple[str, ...] = ()) -> None:
    """Compile each :data:`SHARED` kernel (but those in ``skip``) that is neither cached nor being
    compiled by another process; one that is, is left to it."""
    for name, (module, kernel, warm) in SHARED.items():
        if name in skip or _done(module, kernel):
            continue
        with compiling_once(name, wait=False) as ours:
            if ours and not _done(module, kernel):
                warm(profile, world, airframe)


def _done(module: str, kernel: str) -> bool:
    if not module:      # the dialect
        from hgam_fly.link.dialect import dialect_ready

        return dialect_ready()
    return cached(module, kernel)


def need(name: str, profile: str, world: str = "paper", airframe: str = "sih-quad") -> None:
    """The :data:`SHARED` kernel ``name`` loaded in this process: after whoever compiles it has
    finished, from the cache; compiled here if nobody has."""
    with compiling_once(name):
        SHARED[name][2](profile, world, airframe)
