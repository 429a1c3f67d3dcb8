"""What the agents' fork server (:mod:`hgam_fly.agent.launcher`) loads once before it forks agents.

Importing this module imports the agent and everything it flies with, and warms up what a
process otherwise pays for on its first call: numba's compiler set-up and the cached kernels of
the world's encoders, greedy's steering, the shipped HGAM actor's forward and the safety filter,
and CasADi's QP solver plugin. A failure here only costs start-up time (each agent then does it
itself), never a mission: every step is guarded.
"""

from __future__ import annotations

import hgam_fly.agent.__main__  # noqa: F401  (the agent's entry point and everything it imports)
from hgam_fly.agent.agent import Agent, AgentConfig
from hgam_fly.agent.policy import load_agent_policy
from hgam_fly.compiling import collector_paused, compiling_once


def _warm_up_role(index: int) -> None:
    """One UAV's hot path, as :meth:`Agent.open` and the first decisions run it: its role's
    encoder, greedy's and the shipped HGAM's action, and the safety filter's QP rows with mates."""
    agent = Agent(AgentConfig(index=index, profile="paper-2m1c", policy="greedy", lockstep=True))
    with compiling_once("encoders"):
        obs, graph, mask = agent.perception.observe()
    agent.policy.act(obs.copy(), graph.copy(), mask.copy())
    try:
        load_agent_policy("hgam", agent.profile, index).act(obs.copy(), graph.copy(), mask.copy())
    except Exception:
        pass
    agent.acc_hor_m_s2 = float(agent.airframe.autopilot.MPC_ACC_HOR)
    with compiling_once("safety-filter"):      # (building the filter compiles its kernels)
        safety = agent._make_safety()
        if safety is not None:
            from hgam_fly.safety.cbf import warm_up

            warm_up(safety.p)


def _warm_up() -> None:
    from hgam_fly.profile import load_profile

    team = load_profile("paper-2m1c").team
    for index in (0, team.muavs):          # a MUAV and a CUAV
        _warm_up_role(index)


try:
    with collector_paused():
        _warm_up()
except Exception:
    pass
