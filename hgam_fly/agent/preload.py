"""What the agents' fork server (:mod:`hgam_fly.agent.launcher`) loads once before it forks agents.

Importing this module imports the agent and everything it flies with, and warms up what a
process otherwise pays for on its first call: numba's compiler set-up and the cached kernels of
the world's encoders, greedy's steering, the shipped HGAM actor's forward and the safety filter,
and CasADi's QP solver plugin; on a first run, also its share of the kernels that either it or the
team runner may compile (:mod:`hgam_fly.agent.warmup`). A failure here only costs start-up time
(each agent then does it itself), never a mission: every step is guarded.
"""

from __future__ import annotations

import hgam_fly.agent.__main__  # noqa: F401  (the agent's entry point and everything it imports)
from hgam_fly.agent.agent import Agent, AgentConfig
from hgam_fly.agent.policy import load_agent_policy
from hgam_fly.agent.warmup import compile_shared
from hgam_fly.compiling import collector_paused, compiling_once

PROFILE = "paper-2m1c"     # the team whose roles the warm-up runs (the kernels fit every team)


def _warm_up_role(index: int, safety: bool) -> None:
    """One UAV's hot path, as :meth:`Agent.open` and the first decisions run it: its role's
    encoder, greedy's and the shipped HGAM's action and, with ``safety``, the safety filter's QP
    rows with mates."""
    agent = Agent(AgentConfig(index=index, profile=PROFILE, policy="greedy", lockstep=True))
    with compiling_once("encoders"):
        obs, graph, mask = agent.perception.observe()
    agent.policy.act(obs.copy(), graph.copy(), mask.copy())
    try:
        load_agent_policy("hgam", agent.profile, index).act(obs.copy(), graph.copy(), mask.copy())
    except Exception:
        pass
    if safety:
        agent.acc_hor_m_s2 = float(agent.airframe.autopilot.MPC_ACC_HOR)
        with compiling_once("safety-filter"):      # (building the filter compiles its kernels)
            filt = agent._make_safety()
            if filt is not None:
                from hgam_fly.safety.cbf import warm_up

                warm_up(filt.p)


def _warm_up() -> None:
    """The MUAV's kernels; then, on a first run, whichever of the team runner's and the agents'
    other kernels nobody has started (:func:`hgam_fly.agent.warmup.compile_shared`); then the
    CUAV's, loaded or compiled, and the safety filter."""
    from hgam_fly.profile import load_profile

    team = load_profile(PROFILE).team
    _warm_up_role(0, safety=False)
    compile_shared(PROFILE)
    _warm_up_role(team.muavs, safety=True)


try:
    with collector_paused():
        _warm_up()
except Exception:
    pass
