"""The ``hgam-fly agent`` and ``hgam-fly fly`` command lines: one agent for one UAV, over MAVLink.

    hgam-fly agent --connect udpin://127.0.0.1:14540 --role muav --index 0 --profile paper-2m1c \
        --policy greedy --lockstep
    hgam-fly fly --connect udpin://0.0.0.0:14540 --role muav --index 0 --profile paper-2m1c --arm
    hgam-fly fly --connect udpin://0.0.0.0:14540 --role muav --index 0 --dry-run

``add_agent_arguments`` / ``add_fly_arguments`` add the options to a parser; ``cmd_agent`` /
``cmd_fly`` run the agent and print its report (one JSON object on stdout); ``python -m
hgam_fly.agent`` is ``hgam-fly agent`` on its own. ``fly`` is the same agent against an external
autopilot, the mission world in shadow mode inside it (:mod:`hgam_fly.agent.fly`).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hgam_fly.argtypes import fraction, nonneg_float, nonneg_int, positive_float, team
from hgam_fly.jsonio import dumps
from hgam_fly.link.team import DEFAULT_TEAM_LINK

if TYPE_CHECKING:   # the agent (CasADi, numba kernels) is imported when one runs, not to parse
    from hgam_fly.agent.agent import AgentConfig

READY = "ready:"


def add_agent_arguments(parser: argparse.ArgumentParser, connect: str = "udpin://127.0.0.1:14540",
                        role_required: bool = False) -> None:
    """The options of ``hgam-fly agent`` (``hgam-fly fly`` adds its own, see :func:`add_fly_arguments`)."""
    parser.add_argument("--connect", default=connect, metavar="URL",
                        help="udpin://HOST:PORT the agent listens on; vehicle i sends to 14540+i (default %(default)s)")
    parser.add_argument("--index", type=nonneg_int, default=0,
                        help="the UAV's index in the team, MUAVs first (default 0)")
    parser.add_argument("--role", choices=("muav", "cuav"), default=None, required=role_required,
                        help="checked against --index" + ("" if role_required else " (default: the index's role)"))
    parser.add_argument("--profile", default="paper-2m1c", metavar="NAME|FILE",
                        help="mission profile (default %(default)s)")
    parser.add_argument("--policy", "--actor", dest="policy", default=None, metavar="greedy|planner|NAME|PATH",
                        help="greedy, greedy-cover, random, planner (plans the episode's layout: --seed; with "
                             "fly, --episode-seed), a shipped learned policy's name or an exported actor folder "
                             "(--actor is the same option; default: the shipped HGAM for the profile, else greedy)")
    parser.add_argument("--lockstep", action="store_true",
                        help="answer the simulator's lockstep clock (HGAM_LOCKSTEP) instead of streaming in real time")
    parser.add_argument("--no-lockstep-hold", action="store_true",
                        help="lockstep: answer every period, instead of holding the setpoint between decisions")
    parser.add_argument("--world", default="paper",
                        help="sim world file: mission units and steps in metres and seconds")
    parser.add_argument("--airframe", default="sih-quad",
                        help="airframe whose limits are used when the vehicle does not answer a parameter read")
    parser.add_argument("--seed", type=nonneg_int, default=0, help="seed of a random-drawing policy (plus the index)")
    parser.add_argument("--setpoint-hz", type=positive_float, default=25.0,
                        help="real time: setpoint rate, at least 20 Hz")
    parser.add_argument("--safety-margin-m", type=nonneg_float, default=None,
                        help="clearance beyond the UAV radius the safety filter keeps, m (default: one mission step)")
    parser.add_argument("--no-safety", action="store_true",
                        help="fly the policy's velocity unfiltered (for measurements)")
    parser.add_argument("--startup-timeout", type=positive_float, default=120.0,
                        help="vehicle seconds for the start-up")
    parser.add_argument("--link-timeout", type=positive_float, default=3.0,
                        help="wall seconds of silence that mean a lost link")
    parser.add_argument("--max-wall", type=positive_float, default=None, help="stop after this many wall seconds")
    parser.add_argument("--report", type=Path, default=None, metavar="FILE", help="also write the report here (JSON)")
    parser.add_argument("--decision-log", type=Path, default=None, metavar="FILE",
                        help="save every decision's observation, action and velocities here (.npz) at the end")


def _agent_fields(args: argparse.Namespace) -> dict:
    return dict(connect=args.connect, index=args.index, role=args.role, profile=args.profile,
                policy=args.policy, lockstep=args.lockstep, lockstep_hold=not args.no_lockstep_hold,
                world=args.world, airframe=args.airframe,
                seed=args.seed, setpoint_hz=args.setpoint_hz, safety_margin_m=args.safety_margin_m,
                safety=not args.no_safety, startup_timeout_s=args.startup_timeout,
                link_timeout_s=args.link_timeout, max_wall_s=args.max_wall, report_path=args.report,
                decision_log=args.decision_log)


def config_from_args(args: argparse.Namespace) -> AgentConfig:
    from hgam_fly.agent.agent import AgentConfig

    return AgentConfig(**_agent_fields(args))


def add_fly_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``hgam-fly fly``: the agent's, plus arming, dry run, the shadow mission and the team."""
    add_agent_arguments(parser, connect="udpin://0.0.0.0:14540")
    parser.add_argument("--team", type=team, default=None, metavar="TEAM",
                        help="fly a whole team (e.g. 2m1c) from this one command: one agent per vehicle, vehicle i "
                             "at --connect's port + i (system id i + 1, as PX4 SITL instances are), the team link on "
                             "loopback among them; no --index or --role")
    parser.add_argument("--team-link", default=None, metavar="URL",
                        help="hear the team mates over this link: udp://HOST:PORT (member i at PORT+i), "
                             "udp://H0:P0,H1:P1,... or udpm://GROUP:PORT (default with --team: "
                             f"{DEFAULT_TEAM_LINK}; without: no team link)")
    parser.add_argument("--team-key", type=Path, default=None, metavar="FILE",
                        help="sign the team link with this key (32 bytes, 64 hex digits or a passphrase); unsigned "
                             "or wrongly signed reports are refused")
    parser.add_argument("--team-wait", type=positive_float, default=0.6, metavar="SECONDS",
                        help="vehicle seconds to wait for the mates' records of a mission step before estimating "
                             "the missing ones (default 0.6: a step and a bit, so a lost record is resent first)")
    parser.add_argument("--team-link-loss", type=fraction, default=0.0, metavar="FRACTION",
                        help="emulate a lossy team link: drop this fraction of what arrives (tests, benchmarks)")
    parser.add_argument("--team-link-latency", type=nonneg_float, default=0.0, metavar="SECONDS",
                        help="emulate a slow team link: deliver reports this many vehicle seconds late")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="with --team: write the mission's metrics in the format of hgam-fly sim --json")
    parser.add_argument("--arm", action="store_true",
                        help="allow the agent to arm and take off; without it a disarmed (or landed) vehicle is "
                             "refused, and only a vehicle already armed and in the air is flown")
    parser.add_argument("--dry-run", action="store_true",
                        help="send nothing that changes the vehicle: perceive, decide and log the setpoints "
                             "(setpoints.csv in the run folder) from the telemetry as it is")
    parser.add_argument("--episode-seed", type=nonneg_int, default=0,
                        help="the shadow mission's layout of PoIs and obstacles (default 0)")
    parser.add_argument("--anchor", choices=("start", "origin"), default="start",
                        help="start: the vehicle's position when the mission starts is its UAV's start position "
                             "in the layout (default); origin: its local NED origin is the world's origin corner")
    parser.add_argument("--run-dir", type=Path, default=None, metavar="DIR",
                        help="where setpoints.csv, agent.json and shadow.json go (default: a new runs/fly/STAMP)")


def cmd_fly(args: argparse.Namespace) -> int:
    """Fly one external vehicle (or dry-run beside it); prints the report as JSON and a summary
    line of the shadow mission. 0 when the mission ended normally, 1 otherwise; a refusal
    (no --arm) raises :class:`~hgam_fly.agent.agent.AgentError` (status 2 from the CLI)."""
    import signal

    if args.team is not None:
        from hgam_fly.agent.squad import cmd_fly_team

        return cmd_fly_team(args)
    if args.role is None:
        from hgam_fly.agent.agent import AgentError

        raise AgentError("--role muav|cuav is needed for one vehicle (checked against --index); "
                         "or fly a whole team with --team TEAM.")
    from hgam_fly.agent.fly import FlyAgent, FlyConfig, shadow_summary

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    # a terminated `fly` (systemd, a parent process) must still command Hold and Land
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        config = FlyConfig(**_agent_fields(args), arm=args.arm, dry_run=args.dry_run, episode_seed=args.episode_seed,
                           anchor=args.anchor, run_dir=args.run_dir, team_link=args.team_link, team_key=args.team_key,
                           team_wait_s=args.team_wait, team_loss=args.team_link_loss,
                           team_latency_s=args.team_link_latency)
        if args.team_link is not None:
            from hgam_fly.agent.teamlink import TeamFlyAgent

            agent = TeamFlyAgent(config)
        else:
            agent = FlyAgent(config)
        agent.open()
        mode = "dry run: nothing will be sent" if args.dry_run else ("may arm" if args.arm else "will not arm")
        print(f"{READY} fly {agent.config.index} ({agent.role}, {agent.policy.name}, {mode}) listening on "
              f"{agent.host}:{agent.port}; run folder {agent.run_dir}", file=sys.stderr, flush=True)
        try:
            report = agent.run()
        finally:
            if agent.shadow.started_s is not None:       # a refusal has no mission to sum up
                print(shadow_summary(agent), file=sys.stderr, flush=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(dumps(report.to_dict()), flush=True)
    return 0 if report.exit_reason == "mission ended" else 1


def _yield_to_the_simulator() -> None:
    """In lockstep the simulator's clock waits for the agents and they for it: what counts is
    throughput, not how soon a woken agent runs. Linux's SCHED_BATCH keeps an agent woken by
    telemetry from taking the simulator's core mid-step (a UDP wake-up is a "sync" one, which
    puts the reader on the sender's core), telemetry it needs only at its next decision. A whole
    mission runs ~15% faster on two cores (``hgam-fly bench sim``). Elsewhere: nothing changes."""
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError):
        pass


def cmd_agent(args: argparse.Namespace) -> int:
    """Run one agent until its mission ends; prints the report as JSON. 0 when the mission ended
    normally, 1 otherwise (link lost, interrupted, left the mission)."""
    from hgam_fly.agent.agent import Agent

    if args.lockstep:
        _yield_to_the_simulator()
    agent = Agent(config_from_args(args))
    agent.open()
    # the team runner waits for this line before it starts the simulator's clock
    print(f"{READY} agent {agent.config.index} ({agent.role}, {agent.policy.name}) listening on "
          f"{agent.host}:{agent.port}", file=sys.stderr, flush=True)
    report = agent.run()
    print(dumps(report.to_dict()), flush=True)
    return 0 if report.exit_reason == "mission ended" else 1
