"""Flying agents: one per UAV, over MAVLink; the code of a companion computer.

- :mod:`~hgam_fly.agent.perception`: a UAV's perception from MAVLink messages -> the world's encoder;
- :mod:`~hgam_fly.agent.tracking`: team mates' constant-velocity Kalman filters (late or lost relay messages);
- :mod:`~hgam_fly.agent.policy`: the policy one UAV flies (greedy through a world of one, exported actors);
- :mod:`~hgam_fly.agent.agent`: :class:`Agent`, start-up, decisions, safety filter, setpoints, shutdown;
- :mod:`~hgam_fly.agent.cli`: ``hgam-fly agent``; ``python -m hgam_fly.agent`` runs one;
- :mod:`~hgam_fly.agent.fly`: ``hgam-fly fly``, the agent against an external autopilot, mission in shadow mode;
- :mod:`~hgam_fly.agent.launcher`, :mod:`~hgam_fly.agent.forkserver`: starting agent processes.

Nothing here imports the training code (``hgam_fly.learning``) or the simulator (``hgam_fly.sim``), not
even inside a function: a companion computer installs neither.
"""

__all__ = ["Agent", "AgentConfig", "AgentError", "AgentReport", "Perception"]


def __getattr__(name: str):
    # Loaded on first use: ``hgam-fly``'s parser and the team runner import this package for a
    # few names, and the agent itself (CasADi, numba's kernels) takes a second to import.
    if name in ("Agent", "AgentConfig", "AgentError", "AgentReport"):
        from hgam_fly.agent import agent

        return getattr(agent, name)
    if name == "Perception":
        from hgam_fly.agent.perception import Perception

        return Perception
    raise AttributeError(f"module 'hgam_fly.agent' has no attribute {name!r}")
