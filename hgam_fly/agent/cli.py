"""The ``hgam-fly agent`` command line: one agent for one UAV, over MAVLink.

    hgam-fly agent --connect udpin://127.0.0.1:14540 --role muav --index 0 --profile paper-2m1c \
        --policy greedy --lockstep

``add_agent_arguments`` adds the options to a parser; ``cmd_agent`` runs the agent and prints its
report (one JSON object on stdout); ``python -m hgam_fly.agent`` is the same command on its own.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hgam_fly.agent.agent import Agent, AgentConfig

READY = "ready:"


def add_agent_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``hgam-fly agent``."""
    parser.add_argument("--connect", default="udpin://127.0.0.1:14540", metavar="URL",
                        help="udpin://HOST:PORT the agent listens on; vehicle i sends to 14540+i (default %(default)s)")
    parser.add_argument("--index", type=int, default=0, help="the UAV's index in the team, MUAVs first (default 0)")
    parser.add_argument("--role", choices=("muav", "cuav"), default=None,
                        help="checked against --index (default: the index's role)")
    parser.add_argument("--profile", default="paper-2m1c", metavar="NAME|FILE",
                        help="mission profile (default %(default)s)")
    parser.add_argument("--policy", default="greedy", metavar="greedy|random|NAME|PATH",
                        help="greedy, random, a shipped learned policy's name or an exported actor folder")
    parser.add_argument("--lockstep", action="store_true",
                        help="answer the simulator's lockstep clock (HGAM_LOCKSTEP) instead of streaming in real time")
    parser.add_argument("--world", default="paper",
                        help="sim world file: mission units and steps in metres and seconds")
    parser.add_argument("--airframe", default="sih-quad",
                        help="airframe whose limits are used when the vehicle does not answer a parameter read")
    parser.add_argument("--seed", type=int, default=0, help="seed of a random-drawing policy (plus the index)")
    parser.add_argument("--setpoint-hz", type=float, default=25.0, help="real time: setpoint rate, at least 20 Hz")
    parser.add_argument("--safety-margin-m", type=float, default=None,
                        help="clearance beyond the UAV radius the safety filter keeps, m (default: one mission step)")
    parser.add_argument("--no-safety", action="store_true",
                        help="fly the policy's velocity unfiltered (for measurements)")
    parser.add_argument("--startup-timeout", type=float, default=120.0, help="vehicle seconds for the start-up")
    parser.add_argument("--link-timeout", type=float, default=3.0, help="wall seconds of silence that mean a lost link")
    parser.add_argument("--max-wall", type=float, default=None, help="stop after this many wall seconds")
    parser.add_argument("--report", type=Path, default=None, metavar="FILE", help="also write the report here (JSON)")


def config_from_args(args: argparse.Namespace) -> AgentConfig:
    return AgentConfig(connect=args.connect, index=args.index, role=args.role, profile=args.profile,
                       policy=args.policy, lockstep=args.lockstep, world=args.world, airframe=args.airframe,
                       seed=args.seed, setpoint_hz=args.setpoint_hz, safety_margin_m=args.safety_margin_m,
                       safety=not args.no_safety, startup_timeout_s=args.startup_timeout,
                       link_timeout_s=args.link_timeout, max_wall_s=args.max_wall, report_path=args.report)


def cmd_agent(args: argparse.Namespace) -> int:
    """Run one agent until its mission ends; prints the report as JSON. 0 when the mission ended
    normally, 1 otherwise (link lost, interrupted, left the mission)."""
    agent = Agent(config_from_args(args))
    agent.open()
    # the team runner waits for this line before it starts the simulator's clock
    print(f"{READY} agent {agent.config.index} ({agent.role}, {agent.policy.name}) listening on "
          f"{agent.host}:{agent.port}", file=sys.stderr, flush=True)
    report = agent.run()
    print(json.dumps(report.to_dict()), flush=True)
    return 0 if report.exit_reason == "mission ended" else 1
