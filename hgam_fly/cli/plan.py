"""``hgam-fly plan``: the pre-planned mission of one episode as QGroundControl plan files, one per vehicle."""

from __future__ import annotations

import argparse
from pathlib import Path

from hgam_fly.argtypes import nonneg_int, team
from hgam_fly.cli.common import console, out


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan episode ``--seed`` (the layout ``hgam-fly sim --seed N`` flies) and write each vehicle's
    route as ``DIR/vehicle-<sysid>.plan``."""
    import numpy as np

    from hgam_fly.baselines.planner.autopilot import AutopilotMissionMaker
    from hgam_fly.dynamics.airframe import load_world_scale
    from hgam_fly.env.batched import BatchedEnv
    from hgam_fly.link.qgc_plan import write_plan
    from hgam_fly.profile import load_profile

    profile = load_profile(args.profile, team=args.uavs)
    scale = load_world_scale(args.world)
    console.print(f"planning {profile.name} ({profile.team}) episode seed {args.seed} ...")
    env = BatchedEnv(profile, num_envs=1, seed=0, motion="kinematic", auto_reset=False, observe=False)
    env.reset(seeds=np.array([args.seed]))
    missions = AutopilotMissionMaker(profile, scale).missions(env.state, np.asarray(env.altitudes))
    folder = Path(args.out)
    for m in missions:
        path = write_plan(folder / f"vehicle-{m.vehicle + 1}.plan", m.items, m.home, m.speed_m_s)
        kinds = {16: "waypoints", 19: "loiters"}
        counts = {name: sum(it.command == cmd for it in m.items) for cmd, name in kinds.items()}
        out.print(f"vehicle {m.vehicle + 1} ({m.role}, {m.altitude_m:.0f} m): {len(m.items)} items, "
                  + ", ".join(f"{n} {k}" for k, n in counts.items()) + f" -> {path}")
    console.print(f"fly them: hgam-fly sim --profile {args.profile} --uavs {profile.team} --seed {args.seed} "
                  "--policy planner-mission, or upload each file with QGroundControl or MAVSDK")
    return 0


def add_commands(sub) -> None:
    pl = sub.add_parser("plan", help="the pre-planned routes of one episode as QGroundControl .plan files")
    pl.add_argument("--profile", default="paper-2m1c", help="a shipped profile name or a YAML path")
    pl.add_argument("--uavs", type=team, default=None, metavar="TEAM", help="another team, e.g. 3m1c")
    pl.add_argument("--seed", type=nonneg_int, default=0, help="the episode seed (as hgam-fly sim --seed)")
    pl.add_argument("--world", default="paper", help="the sim world file (units to metres, the geodetic origin)")
    pl.add_argument("--out", required=True, metavar="DIR", help="folder for vehicle-<sysid>.plan")
    pl.set_defaults(func=cmd_plan)
