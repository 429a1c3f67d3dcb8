"""``hgam-fly profiles``: the shipped mission profiles, one line each."""

from __future__ import annotations

import argparse

from rich.table import Table

from hgam_fly.cli.common import out


def cmd_profiles(args: argparse.Namespace) -> int:
    from hgam_fly.profile import load_profile
    from hgam_fly.resources import shipped_profiles

    table = Table(title="shipped mission profiles")
    for col in ("name", "team", "view", "workspace", "PoIs", "steps", "events", "description"):
        table.add_column(col)
    for name in shipped_profiles():
        p = load_profile(name)
        w, h, z = p.world.size
        table.add_row(name, str(p.team), p.observation.view, f"{w:g}x{h:g}x{z:g}", str(p.pois.count),
                      str(p.world.max_steps), str(len(p.events)), p.description)
    out.print(table)
    return 0


def add_commands(sub) -> None:
    pr = sub.add_parser("profiles", help="list the shipped mission profiles")
    pr.set_defaults(func=cmd_profiles)
