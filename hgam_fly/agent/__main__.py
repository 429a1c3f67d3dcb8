"""``python -m hgam_fly.agent ...``: one agent process (the team runners start these);
``python -m hgam_fly.agent fly ...`` is ``hgam-fly fly`` for one vehicle.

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
    from hgam_fly.agent.cli import add_agent_arguments, add_fly_arguments, cmd_agent, cmd_fly

    signal.signal(signal.SIGTERM, _interrupt)
    argv = sys.argv[1:] if argv is None else list(argv)
    fly = bool(argv) and argv[0] == "fly"
    parser = argparse.ArgumentParser(prog="python -m hgam_fly.agent" + (" fly" if fly else ""),
                                     description="one hgam-fly agent for one UAV")
    (add_fly_arguments if fly else add_agent_arguments)(parser)
    args = parser.parse_args(argv[1:] if fly else argv)
    try:
        return cmd_fly(args) if fly else cmd_agent(args)
    except HgamFlyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
