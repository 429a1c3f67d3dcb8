"""``hgam-fly fly --team 2m1c --connect udpin://0.0.0.0:14540 ...``: a whole team from one command.

One ``hgam-fly fly`` agent per vehicle, as on one companion computer each: agent ``i`` listens on
``--connect``'s port ``+ i`` for vehicle ``i`` (system id ``i + 1``, the PX4 SITL multi-vehicle
plan), and the agents hear each other over the team link (``--team-link``, default loopback among
them, :data:`hgam_fly.link.team.DEFAULT_TEAM_LINK`). ``--policy``, ``--episode-seed``,
``--lockstep``, ``--arm`` and ``--dry-run`` go to every agent. While they fly it prints the team's
progress from the leader's log; at the end, the team's five metrics (the leader's shadow world)
and whether the members' worlds agree (their digests), and writes one run folder:
``agent-<i>/`` per agent (its setpoints, report, shadow and team summary), ``agent-<i>.log``
and ``team.json``. ``--json FILE`` writes the format of ``hgam-fly sim --json``.

Ctrl-C or SIGTERM stops every agent (each commands Hold and Land on its way out); no process is
left behind.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
import time
from pathlib import Path
from urllib.parse import urlsplit

from hgam_fly.agent.launcher import AgentLauncher, ForkedAgent
from hgam_fly.errors import HgamFlyError
from hgam_fly.jsonio import write_json
from hgam_fly.link.team import DEFAULT_TEAM_LINK
from hgam_fly.link.tlog import new_run_dir
from hgam_fly.world.metrics import METRICS, summarize

DEFAULT_TEAM_DIR = Path("runs") / "fly-team"
STOP_TIMEOUT_S = 10.0
PROGRESS_EVERY_S = 1.0


class SquadError(HgamFlyError):
    """A team of agents cannot be started as asked."""


def _connect_base(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    if parts.scheme != "udpin" or parts.port is None:
        raise SquadError(f"--connect {url!r}: a team listens with udpin://HOST:PORT (vehicle i at PORT+i), "
                         "e.g. udpin://0.0.0.0:14540.")
    return parts.hostname or "0.0.0.0", parts.port


def _agent_argv(args: argparse.Namespace, i: int, role: str, host: str, port: int, run_dir: Path) -> list[str]:
    argv = ["fly", "--connect", f"udpin://{host}:{port + i}", "--index", str(i), "--role", role,
            "--profile", str(args.profile), "--world", str(args.world), "--airframe", str(args.airframe),
            "--seed", str(args.seed), "--episode-seed", str(args.episode_seed), "--anchor", args.anchor,
            "--team-link", args.team_link or DEFAULT_TEAM_LINK, "--team-wait", str(args.team_wait),
            "--team-link-loss", str(args.team_link_loss), "--team-link-latency", str(args.team_link_latency),
            "--run-dir", str(run_dir / f"agent-{i}"), "--link-timeout", str(args.link_timeout),
            "--startup-timeout", str(args.startup_timeout)]
    if args.policy is not None:
        argv += ["--policy", args.policy]
    if args.team_key is not None:
        argv += ["--team-key", str(args.team_key)]
    if args.max_wall is not None:
        argv += ["--max-wall", str(args.max_wall)]
    for flag, on in (("--lockstep", args.lockstep), ("--arm", args.arm), ("--dry-run", args.dry_run),
                     ("--no-safety", args.no_safety)):
        if on:
            argv.append(flag)
    return argv


def _stop(procs: list, timeout_s: float) -> list[int | None]:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + timeout_s
    for p in procs:
        while p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        if p.poll() is None:
            p.kill()
            try:
                p.wait(2.0)
            except (subprocess.TimeoutExpired, TimeoutError):
                pass
    return [p.poll() for p in procs]


def fly_team(args: argparse.Namespace, progress=print, kill_at_step: dict[int, int] | None = None) -> dict:
    """Fly the team of ``args`` (the ``hgam-fly fly`` options); returns the team's summary.
    ``kill_at_step``: ``{agent index: step}``, SIGKILL that agent once the leader reports that
    step (its progress lines come every 50 steps), as a crashed companion computer."""
    from hgam_fly.profile import load_profile

    profile = load_profile(args.profile)
    if args.team != str(profile.team):
        raise SquadError(f"--team {args.team}: profile {profile.name!r} flies {profile.team}; a team of another "
                         "size needs a profile of that team (pass --profile FILE).")
    if args.index != 0 or args.role is not None:
        raise SquadError("--team starts every agent itself: drop --index and --role.")
    host, port = _connect_base(args.connect)
    run_dir = Path(args.run_dir) if args.run_dir is not None else new_run_dir(DEFAULT_TEAM_DIR)
    run_dir.mkdir(parents=True, exist_ok=True)
    m = profile.team.muavs
    launcher = AgentLauncher()
    procs: list[subprocess.Popen | ForkedAgent] = []
    logs = [run_dir / f"agent-{i}.log" for i in range(profile.team.size)]
    wall0 = time.perf_counter()

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    codes: list[int | None] = []
    try:
        for i in range(profile.team.size):
            argv = _agent_argv(args, i, "muav" if i < m else "cuav", host, port, run_dir)
            procs.append(launcher.start(argv, logs[i]))
        shown = 0
        kills = dict(kill_at_step or {})
        killed: dict[int, int] = {}
        while any(p.poll() is None for p in procs):
            time.sleep(PROGRESS_EVERY_S if not kills else 0.05)
            lines = [ln for ln in (logs[0].read_text(errors="replace").splitlines() if logs[0].exists() else [])
                     if ln.startswith("team step")]
            for line in lines[shown:]:
                progress(f"  {line}")
            shown = len(lines)
            step = int(lines[-1].split()[2].split("/")[0]) if lines else -1
            for i, at in list(kills.items()):
                if step >= at and procs[i].poll() is None:
                    procs[i].kill()
                    killed[i] = step
                    del kills[i]
        codes = [p.poll() for p in procs]
    finally:
        if any(p.poll() is None for p in procs):
            codes = _stop(procs, STOP_TIMEOUT_S)
        signal.signal(signal.SIGTERM, previous)
    members = []
    for i in range(profile.team.size):
        path = run_dir / f"agent-{i}" / "team.json"
        members.append(json.loads(path.read_text()) if path.is_file() else None)
    done = [t for t in members if t is not None]
    if not done:
        tails = {i: logs[i].read_text(errors="replace")[-600:] for i in range(len(logs)) if logs[i].exists()}
        raise SquadError(f"no agent of the team finished its mission; see {run_dir} (agent 0's log ends: "
                         f"{tails.get(0, '')!r}).")
    lead = done[0]
    finals = {(t["applied"], t["digest"]) for t in done}
    summary = {"profile": profile.name, "team": str(profile.team), "episode_seed": args.episode_seed,
               "steps": lead["steps"], "cause": lead["cause"], "metrics": lead["metrics"],
               "agree": len(finals) == 1, "finished": len(done),    # (agree: every member that finished)
               "disagreements": sum(t["disagreements"] for t in done),
               "estimated": sum(t["estimated"] for t in done), "exit_codes": codes, "killed": killed,
               "wall_s": round(time.perf_counter() - wall0, 3), "run_dir": str(run_dir), "members": members}
    write_json(run_dir / "team.json", summary)
    return summary


def cmd_fly_team(args: argparse.Namespace) -> int:
    from hgam_fly.profile import load_profile
    from hgam_fly.registry import default_policy

    if args.policy is None:
        args.policy = default_policy(load_profile(args.profile))
    print(f"team {args.team}: {args.policy} agents, episode seed {args.episode_seed}, "
          f"{'lockstep' if args.lockstep else 'real time'}, team link {args.team_link or DEFAULT_TEAM_LINK}"
          f"{', signed' if args.team_key else ''}; starting ...", flush=True)
    s = fly_team(args)
    values = "  ".join(f"{k} {s['metrics'][k]:.3f}" for k in METRICS if isinstance(s["metrics"].get(k), float)
                       and math.isfinite(s["metrics"][k]))
    agree = (f"the worlds of the {s['finished']} members that finished agree" if s["agree"] else
             f"the members' worlds DISAGREE ({s['disagreements']} digest differences, {s['estimated']} estimates)")
    print(f"team mission: {s['steps']} steps, {s['cause'] or 'stopped'}; {values}; {agree} "
          f"({s['wall_s']:.1f} s wall); run folder {s['run_dir']}", flush=True)
    if args.json:
        episode = {"seed": args.episode_seed, "steps": s["steps"], "cause": s["cause"], "metrics": s["metrics"],
                   "wall_s": s["wall_s"], "run_dir": s["run_dir"], "agree": s["agree"]}
        write_json(args.json, {"profile": s["profile"], "policy": args.policy, "episodes": [episode],
                               "summary": summarize([s["metrics"]])})
    return 0 if s["cause"] == "time limit" and all(c == 0 for c in s["exit_codes"]) else 1
