"""``hgam-fly agent`` and ``hgam-fly fly``: one flying agent, beside our simulator or an external autopilot.

The options and the commands live with the agent (:mod:`hgam_fly.agent.cli`), so that
``python -m hgam_fly.agent`` on a companion computer needs nothing of this package.
"""

from __future__ import annotations

import argparse


def cmd_agent(args: argparse.Namespace) -> int:
    from hgam_fly.agent.cli import cmd_agent as run

    return run(args)


def cmd_fly(args: argparse.Namespace) -> int:
    from hgam_fly.agent.cli import cmd_fly as run

    return run(args)


def add_commands(sub) -> None:
    from hgam_fly.agent.cli import add_agent_arguments, add_fly_arguments

    ag = sub.add_parser("agent", help="one flying agent: perception, policy, safety layer, MAVLink setpoints")
    add_agent_arguments(ag)
    ag.set_defaults(func=cmd_agent)

    fl = sub.add_parser("fly", help="the agent against an external autopilot (PX4 SITL or real), shadow mission")
    add_fly_arguments(fl)
    fl.set_defaults(func=cmd_fly)
