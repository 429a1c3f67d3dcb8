"""``python -m hgam_fly.agent ...``: one agent process (the team runner spawns these).

SIGTERM is turned into KeyboardInterrupt so that a terminated agent still commands Hold and Land.
Errors raised on purpose print as one sentence with exit status 2.
"""

from __future__ import annotations

import argparse
import signal
import sys

from hgam_fly.errors import HgamFlyError


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    from hgam_fly.agent.cli import add_agent_arguments, cmd_agent

    signal.signal(signal.SIGTERM, _interrupt)
    parser = argparse.ArgumentParser(prog="python -m hgam_fly.agent", description="one hgam-fly agent for one UAV")
    add_agent_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return cmd_agent(args)
    except HgamFlyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
