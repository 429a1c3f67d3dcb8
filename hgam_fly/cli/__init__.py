"""hgam-fly: learn and fly real-time coordination of mission and charging UAV teams.

    hgam-fly sim --uavs 2m1c                 # the whole mission over MAVLink, one agent per UAV
    hgam-fly eval --profile paper-2m1c --policy greedy,planner --episodes 100 --seed 0
    hgam-fly train --profile paper-2m1c --algo hgam --seed 0
    hgam-fly train --profile paper-2m1c --seeds 0,1,2 --ray   # three seeds as Ray tasks, a summary
    hgam-fly sweep benchmarks/sweep-recipe.yaml --ray         # a search over settings on Ray Tune
    hgam-fly export --checkpoint runs/RUN --out policies/paper-2m1c-hgam
    hgam-fly sim --no-agents --uavs 2m1c     # the vehicles alone, for any MAVLink client
    hgam-fly plan --seed 0 --out plans/      # the pre-planned routes as QGroundControl .plan files
    hgam-fly fly --connect udpin://0.0.0.0:14540 --role muav --index 0 --arm   # PX4 SITL or a real vehicle
    hgam-fly bench env|sim|learner|agent|safety|gap|relay|team|rollouts
    hgam-fly profiles

One module per command group (``evaluate``, ``train``, ``sim``, ``plan``, ``fly``, ``bench``, ``profiles``),
each adding its parsers with ``add_commands(sub)``; the parsers import nothing heavy. Errors we
raise on purpose (:class:`hgam_fly.errors.HgamFlyError`) are printed as one sentence and exit with
status 2, as argparse's own errors do; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import sys

from hgam_fly.errors import HgamFlyError


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad option is one line: what was wrong, and where the help is."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from hgam_fly.cli import bench, evaluate, fly, plan, profiles, sim, train

    lines = __doc__.split("\n")
    parser = _Parser(prog="hgam-fly", description=lines[0], epilog="\n".join(lines[2:13]),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for group in (evaluate, train, bench, sim, plan, fly, profiles):
        group.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from hgam_fly.cli.common import console
    from hgam_fly.provenance import code_version

    code_version()     # the commit this run starts on, kept for its --json files (the tree may move on)
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except HgamFlyError as err:
        console.print(f"[red]error:[/red] {err}", highlight=False, soft_wrap=True)   # one line, unwrapped
        return 2
    except KeyboardInterrupt:
        console.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
