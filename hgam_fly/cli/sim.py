"""``hgam-fly sim``: the multirotor simulator, with one flying agent per UAV or with the vehicles alone."""

from __future__ import annotations

import argparse
from pathlib import Path

from hgam_fly.argtypes import fraction, nonneg_float, nonneg_int, positive_float, positive_int, team
from hgam_fly.cli.common import METRIC_LABELS, console, fmt_metric, out, save_json
from hgam_fly.errors import HgamFlyError
from hgam_fly.sim.endpoint import DEFAULT_STREAM_HZ
from hgam_fly.sim.runner import DEFAULT_TLOG_DIR, LOCKSTEP_PERIOD_S, REALTIME_PERIOD_S


def cmd_sim(args: argparse.Namespace) -> int:
    """With ``--no-agents`` the vehicles alone; otherwise the whole mission flown over MAVLink by
    one agent process per UAV (lockstep unless ``--realtime``)."""
    if args.no_agents:
        if args.relay_loss is not None or args.relay_latency is not None:
            raise HgamFlyError("--relay-loss and --relay-latency degrade the team relay between flying agents; "
                               "drop them with --no-agents (the vehicles alone keep the nominal relay).")
        return cmd_vehicles_alone(args)
    vehicles_only = _vehicles_only_options(args)
    if vehicles_only:
        them = "it" if len(vehicles_only) == 1 else "them"
        raise HgamFlyError(f"{', '.join(vehicles_only)}: only the vehicles alone take {them} (add --no-agents), "
                           f"or drop {them}; a mission's episode is --seed.")
    from hgam_fly.agent.launcher import AgentLauncher

    AgentLauncher().prepare()   # the agents' fork server loads their modules while this process loads its own
    from hgam_fly.compiling import compile_notes
    from hgam_fly.profile import load_profile
    from hgam_fly.registry import default_policy, policy_profile, resolve
    from hgam_fly.sim.mission_flight import PLANNER_MISSION, fly_autopilot_missions
    from hgam_fly.sim.team import fly_mission

    profile_name = args.profile or "paper-2m1c"
    profile = load_profile(profile_name, team=args.uavs)
    policy = args.policy or default_policy(profile)
    autopilot = policy == PLANNER_MISSION      # no agents: the plan uploaded as autopilot missions
    if args.plans is not None and not autopilot:
        raise HgamFlyError(f"--plans gives the missions of --policy {PLANNER_MISSION}; add that, or drop --plans.")
    if not autopilot:
        resolve(policy, profile)   # an unknown name fails here, before any vehicle or agent starts
    flown = profile if autopilot else policy_profile(policy, profile)   # in the layout the policy reads
    if flown != load_profile(profile_name):
        # another team or layout than the file's: the agents and the mission world read this copy
        import tempfile

        from hgam_fly.profile import write_profile

        folder = Path(tempfile.mkdtemp(prefix="hgam-fly-profile-"))
        profile_name = str(write_profile(flown, folder / f"{flown.name}-{flown.team}.yaml"))
    profile = flown
    if args.policy is None:
        from hgam_fly.runtime.actors import shipped_policy_dir

        folder = shipped_policy_dir(policy, profile)
        which = f"the shipped policies/{folder.name}/" if folder is not None else "greedy: no shipped HGAM fits"
        console.print(f"policy: {policy} (the default: {which})")
    summaries = []
    for episode in range(args.episodes):
        seed = args.seed + episode
        console.print(f"[bold]{profile.name}[/bold] episode seed {seed}: {profile.team} team, policy {policy}, "
                      f"{'real time' if args.realtime else 'lockstep'}; starting vehicles and "
                      f"{'uploading their missions' if autopilot else 'agents'} ...")

        def progress(sim) -> None:
            if sim.mission is not None:
                console.print(f"  {sim.mission.status()}", highlight=False)

        relay = {k: v for k, v in (("relay_loss", args.relay_loss), ("relay_latency_s", args.relay_latency))
                 if v is not None}
        ports = {"base_port": args.base_port, "bind_base_port": args.bind_base_port}
        with compile_notes(console):
            if autopilot:
                if relay:
                    raise HgamFlyError("--relay-loss and --relay-latency degrade the agents' team relay; the "
                                       f"{PLANNER_MISSION} flies without agents: drop them.")
                if args.period is not None:
                    raise HgamFlyError(f"--period sets the agents' loop; the {PLANNER_MISSION} flies without "
                                       "agents: drop it.")
                result = fly_autopilot_missions(profile_name, seed=seed, lockstep=not args.realtime,
                                                tlog_dir=args.tlog_dir, world=args.world, airframe=args.airframe,
                                                progress=progress, plan_dir=args.plans, **ports)
            else:
                result = fly_mission(profile_name, policy=policy, seed=seed, lockstep=not args.realtime, **relay,
                                     tlog_dir=args.tlog_dir, world=args.world, airframe=args.airframe,
                                     period_s=args.period, progress=progress, **ports,
                                     note=lambda text: console.print(f"  {text}", highlight=False))
        m = result.metrics
        out.print(f"episode seed {seed}: {result.steps}/{result.max_steps} steps, {result.cause or 'ended'}; "
                  + "  ".join(f"{METRIC_LABELS[k]} {fmt_metric(m[k])}" for k in METRIC_LABELS)
                  + f"  ({result.wall_s:.1f} s wall, flight {result.flight_wall_s:.1f} s)")
        if result.trace is not None:
            from hgam_fly.evaluation.plot import plot_traces

            path = plot_traces([result.trace], result.run_dir / "trajectory.png",
                               title=f"{profile.name} over MAVLink: {policy}, episode seed {seed}")
            console.print(f"  run folder {result.run_dir}: metrics.json, trajectory.png, one .tlog per vehicle "
                          f"({path.name})")
        summaries.append({"seed": seed, "steps": result.steps, "cause": result.cause, "metrics": m,
                          "wall_s": result.wall_s, "run_dir": str(result.run_dir)})
    if args.json:
        from hgam_fly.world.metrics import summarize

        save_json(args.json, {"profile": profile.name, "policy": policy, "episodes": summaries,
                              "summary": summarize([e["metrics"] for e in summaries])})
    return 0


def _vehicles_only_options(args: argparse.Namespace) -> list[str]:
    """The options given that only ``sim --no-agents`` (the vehicles alone) reads."""
    given = (("--duration", args.duration is not None), ("--episode-seed", args.episode_seed != 0),
             ("--port-stride", args.port_stride != 1), ("--bind", args.bind != "127.0.0.1"),
             ("--remote-host", args.remote_host != "127.0.0.1"), ("--gcs", bool(args.gcs)),
             ("--signing-key", args.signing_key is not None), ("--stream-rate", bool(args.stream_rate)))
    return [name for name, is_given in given if is_given]


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        return (host or "127.0.0.1"), int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT, e.g. 127.0.0.1:14550") from None


def _rate(text: str) -> tuple[str, float]:
    name, _, hz = text.partition("=")
    name = name.strip().upper()
    if name not in DEFAULT_STREAM_HZ:
        raise argparse.ArgumentTypeError(f"unknown stream {name!r}; streams are {', '.join(DEFAULT_STREAM_HZ)}")
    try:
        return name, float(hz)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=HZ, e.g. LOCAL_POSITION_NED=50") from None


def add_sim_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``hgam-fly sim``."""
    parser.add_argument("--uavs", type=team, default=None,
                        help="team <M>m<C>c: M mission UAVs, C charging UAVs (default: the profile's team, else 2m1c)")
    parser.add_argument("--no-agents", action="store_true",
                        help="run the vehicles alone: any MAVLink client (MAVSDK, MAVProxy, QGC) can fly them")
    parser.add_argument("--lockstep", action="store_true",
                        help="lockstep clock: time advances when every vehicle's client is done with the step")
    parser.add_argument("--duration", type=positive_float, default=None,
                        help="simulated seconds to run (default: until Ctrl-C)")
    parser.add_argument("--period", type=positive_float, default=None,
                        help=f"control period in s (default {REALTIME_PERIOD_S} real time, "
                             f"{LOCKSTEP_PERIOD_S} lockstep)")
    parser.add_argument("--seed", type=nonneg_int, default=0)
    parser.add_argument("--base-port", type=int, default=None,
                        help="vehicle i sends to BASE+stride*i (default 14540, or 15540 for teams over 10)")
    parser.add_argument("--bind-base-port", type=int, default=None,
                        help="vehicle i binds BIND+stride*i (default 14580, or 16540 for teams over 10; 0: any)")
    parser.add_argument("--port-stride", type=positive_int, default=1,
                        help="ports between vehicles (ArduPilot SITL style: 10)")
    parser.add_argument("--bind", default="127.0.0.1", help="address the vehicles bind (default loopback only)")
    parser.add_argument("--remote-host", default="127.0.0.1", help="address the vehicles send to")
    parser.add_argument("--gcs", type=_host_port, action="append", default=[], metavar="HOST:PORT",
                        help="also stream every vehicle to this address, e.g. QGroundControl at 127.0.0.1:14550")
    parser.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                        help="MAVLink 2 signing key file (32 bytes, 64 hex digits or a passphrase)")
    parser.add_argument("--tlog-dir", type=Path, default=DEFAULT_TLOG_DIR, help="where the per-vehicle .tlog go")
    parser.add_argument("--stream-rate", type=_rate, action="append", default=[], metavar="NAME=HZ",
                        help="telemetry rate, e.g. LOCAL_POSITION_NED=50 (0 turns a stream off)")
    parser.add_argument("--airframe", default="sih-quad", help="airframe name or YAML file (default sih-quad)")
    parser.add_argument("--world", default="paper", help="sim world file: scale and geodetic origin (default paper)")
    parser.add_argument("--profile", default=None, metavar="NAME|FILE",
                        help="run this mission profile's world beside the vehicles (e.g. paper-2m1c): PoIs, mission "
                             "energy, charging, collisions; the run ends with the episode and prints its metrics")
    parser.add_argument("--episode-seed", type=nonneg_int, default=0,
                        help="with --profile: which episode (layout of PoIs and obstacles) to fly (default 0)")


def cmd_vehicles_alone(args: argparse.Namespace) -> int:
    """``hgam-fly sim --no-agents``: run the vehicles, print where to connect and a status line."""
    from rich.console import Console

    from hgam_fly.link.px4 import mode_name
    from hgam_fly.sim.runner import Simulator, run_sim

    console = Console(stderr=True, soft_wrap=True)

    def on_start(sim: Simulator) -> None:
        clock = "lockstep" if args.lockstep else "real time"
        team = str(sim.mission.profile.team) if sim.mission is not None else (args.uavs or "2m1c")
        console.print(f"[bold]{len(sim.endpoints)} vehicles[/bold] ({team}), {clock}, "
                      f"period {sim.clock.period_s * 1e3:.0f} ms, signing {'on' if args.signing_key else 'off'}")
        for ep in sim.endpoints:
            console.print(f"  vehicle {ep.index} (system {ep.sysid}): {ep.bound[0]}:{ep.bound[1]} -> "
                          f"{ep.remote[0]}:{ep.remote[1]}")
        p0 = sim.endpoints[0].remote[1]
        console.print(f"  MAVSDK: udpin://0.0.0.0:{p0}   MAVProxy: mavproxy.py --master=udpin:127.0.0.1:{p0}   "
                      "QGroundControl: add --gcs 127.0.0.1:14550")
        if sim.tlogs:
            console.print(f"  logs: {sim.tlogs[0].path.parent}/")
        if sim.mission is not None:
            m = sim.mission
            layers = ", ".join(f"{a:.0f}" for a in m.altitudes_m)
            console.print(f"  mission {m.profile.name}, episode seed {m.episode_seed}: {m.profile.world.max_steps} "
                          f"steps of {m.step_s} s; altitude layers (m above ground, vehicle order): {layers}")

    def progress(sim: Simulator) -> None:
        parts = []
        for i, ep in enumerate(sim.endpoints[:6]):
            s = sim.fleet.snapshot(i)
            parts.append(f"{ep.sysid}:{mode_name(s.main_mode, s.sub_mode)}{'*' if s.armed else ''} "
                         f"({s.pos_ned_m[0]:.1f},{s.pos_ned_m[1]:.1f},{s.pos_ned_m[2]:.1f}) {s.battery_remaining:.0%}")
        more = f" +{len(sim.endpoints) - 6}" if len(sim.endpoints) > 6 else ""
        console.print(f"t={sim.clock.sim_time_s:7.1f} s | " + " | ".join(parts) + more, highlight=False)
        if sim.mission is not None:
            console.print("  " + sim.mission.status(), highlight=False)

    report = run_sim(team=args.uavs, base_port=args.base_port, realtime=not args.lockstep,
                     duration_s=args.duration, signing_key=args.signing_key, tlog_dir=args.tlog_dir,
                     seed=args.seed, period_s=args.period, bind_base_port=args.bind_base_port,
                     port_stride=args.port_stride, bind_host=args.bind, remote_host=args.remote_host,
                     extra_remotes=tuple(args.gcs), stream_hz=dict(args.stream_rate), airframe=args.airframe,
                     world=args.world, profile=args.profile, episode_seed=args.episode_seed,
                     progress=progress, on_start=on_start)
    console.print(report.summary())
    for path in report.tlogs:
        console.print(f"  {path}")
    return 0


def add_commands(sub) -> None:
    sm = sub.add_parser("sim", help="the multirotor simulator: one PX4-style MAVLink endpoint per UAV")
    add_sim_arguments(sm)
    sm.add_argument("--policy", default=None, metavar="greedy|random|hgam|planner-mission|PATH",
                    help="the agents' policy (default: the shipped HGAM policy, else greedy); planner-mission: no "
                         "agents, the pre-planned routes uploaded to the autopilots and flown in AUTO.MISSION")
    sm.add_argument("--episodes", type=positive_int, default=1, help="missions to fly, seeds --seed, --seed+1, ...")
    sm.add_argument("--realtime", action="store_true", help="fly in real time instead of lockstep")
    sm.add_argument("--relay-loss", type=fraction, default=None, metavar="FRACTION",
                    help="fraction of team-relay copies lost (default: the simulator's nominal relay, no loss)")
    sm.add_argument("--relay-latency", type=nonneg_float, default=None, metavar="SECONDS",
                    help="team-relay latency (default: the simulator's nominal 50 ms)")
    sm.add_argument("--plans", default=None, metavar="DIR",
                    help="with --policy planner-mission: fly DIR/vehicle-<sysid>.plan (from hgam-fly plan, "
                         "or QGroundControl) instead of planning the episode")
    sm.add_argument("--json", default=None, metavar="FILE", help="write every episode's metrics as JSON")
    sm.set_defaults(func=cmd_sim)
