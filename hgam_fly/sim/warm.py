"""The vehicles' autopilot compiled (or loaded from numba's disk cache) before a fleet is built.

On the first run after an install :func:`hgam_fly.sim.team.fly_mission` calls
:func:`warm_autopilot` after the mission world is built, while the agents' fork server compiles
the agents' kernels on the other core; what is left after that is shared between the two
(:mod:`hgam_fly.agent.warmup`).
"""

from __future__ import annotations

from hgam_fly.sim.fleet import Fleet


def warm_autopilot(airframe: str = "sih-quad") -> None:
    """A one-vehicle fleet built: its first tick compiles (or loads) the autopilot's kernels. The
    mode entries a command runs are its kernels' Python source: nothing more to compile."""
    Fleet(1, airframe=airframe)
