"""Per-decision latency of the flying agents: perception + policy + safety layer.

    result = run_agent_bench(policy="greedy")      # one whole mission over MAVLink, lockstep
    print(format_agent_bench(result))

Each agent times every decision it makes (from the perception it holds to the certified
velocity, :class:`hgam_fly.agent.agent.AgentReport`); the figures are its p50, p99 and maximum,
per agent, from one mission flown by ``hgam-fly sim`` with one agent process per UAV.
"""

from __future__ import annotations

import os
from typing import Any


def run_agent_bench(policy: str = "greedy", profile: str = "paper-2m1c", seed: int = 0,
                    tlog_dir: str = "runs/bench-agent") -> dict[str, Any]:
    from hgam_fly.agent.team import fly_mission

    result = fly_mission(profile, policy=policy, seed=seed, lockstep=True, tlog_dir=tlog_dir)
    agents = []
    for i, rep in enumerate(result.agents):
        rep = rep or {}
        agents.append({"index": i, "role": rep.get("role"), "decisions": rep.get("decisions"),
                       "p50_ms": rep.get("latency_p50_ms"), "p99_ms": rep.get("latency_p99_ms"),
                       "max_ms": rep.get("latency_max_ms"),
                       "safety_interventions": rep.get("interventions"),
                       "safety_fallbacks": rep.get("fallbacks")})
    return {"policy": policy, "profile": profile, "seed": seed, "steps": result.steps, "cause": result.cause,
            "mission_wall_s": result.wall_s, "agents": agents, "load_avg_1m": os.getloadavg()[0]}


def format_agent_bench(result: dict[str, Any]) -> str:
    lines = [f"agent decisions ({result['policy']} on {result['profile']}, one mission of {result['steps']} steps, "
             f"{result['mission_wall_s']:.1f} s wall, load {result['load_avg_1m']:.1f}):"]
    for a in result["agents"]:
        def ms(v):
            return "n/a" if v is None else f"{v:.2f}"
        lines.append(f"  UAV {a['index']} ({a['role']}): {a['decisions']} decisions, p50 {ms(a['p50_ms'])} ms, "
                     f"p99 {ms(a['p99_ms'])} ms, max {ms(a['max_ms'])} ms; safety interventions "
                     f"{a['safety_interventions']}, fallbacks {a['safety_fallbacks']}")
    return "\n".join(lines)
