"""What the agents' fork server (:mod:`hgam_fly.agent.launcher`) loads once before it forks agents.

Importing this module imports the agent and everything it flies with, and warms up what a
process otherwise pays for on its first call: numba's compiler set-up and the cached kernels of
the world's encoder, greedy's steering, the shipped HGAM actor's forward, and CasADi's QP
solver plugin. A failure here only costs start-up time (each agent then does it itself), never
a mission: every step is guarded.
"""

from __future__ import annotations

import numpy as np

import hgam_fly.agent.__main__  # noqa: F401  (the agent's entry point and everything it imports)
from hgam_fly.agent.agent import Agent, AgentConfig
from hgam_fly.agent.policy import load_agent_policy


def _warm_up() -> None:
    agent = Agent(AgentConfig(index=0, profile="paper-2m1c", policy="greedy", lockstep=True))
    obs, graph, mask = agent.perception.observe()
    agent.policy.act(obs.copy(), graph.copy(), mask.copy())
    try:
        load_agent_policy("hgam", agent.profile, 0).act(obs.copy(), graph.copy(), mask.copy())
    except Exception:
        pass
    safety = agent._make_safety()
    if safety is not None:
        from hgam_fly.safety.cbf import SafetyState

        safety.certify(SafetyState(pos=np.zeros(2), vel=np.zeros(2), ranges=agent.perception.laser), np.zeros(2))


try:
    _warm_up()
except Exception:
    pass
