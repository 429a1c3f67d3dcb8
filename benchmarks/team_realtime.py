"""A team on external autopilots in real time: the vehicles alone in real time (as PX4 SITL runs),
``hgam-fly fly --team 2m1c`` against them without ``--lockstep``, one whole mission (about six
minutes of wall time), and every agent's decision latency.

    python benchmarks/team_realtime.py --json docs/figures/team-realtime.json

The figures: the mission's end and metrics, whether the members' worlds agreed, and each agent's
decision p50 / p99 (perception, policy and safety QP), to set beside ``hgam-fly bench agent``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402

BASE_PORT = 44540
TEAM_LINK = "udp://127.0.0.1:45640"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=None, metavar="FILE")
    ap.add_argument("--episode-seed", type=int, default=0)
    args = ap.parse_args()
    hgam = [sys.executable, "-m", "hgam_fly.cli"]
    with tempfile.TemporaryDirectory(prefix="hgam-team-rt-") as tmp:
        tmp = Path(tmp)
        sim = subprocess.Popen([*hgam, "sim", "--no-agents", "--uavs", "2m1c", "--base-port", str(BASE_PORT),
                                "--bind-base-port", str(BASE_PORT + 2000), "--duration", "600",
                                "--tlog-dir", str(tmp / "tlog")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            time.sleep(2.0)
            t0 = time.perf_counter()
            fly = subprocess.run([*hgam, "fly", "--team", "2m1c", "--connect", f"udpin://127.0.0.1:{BASE_PORT}",
                                  "--arm", "--team-link", TEAM_LINK, "--episode-seed", str(args.episode_seed),
                                  "--run-dir", str(tmp / "team"), "--max-wall", "540", "--json", str(tmp / "t.json")],
                                 capture_output=True, text=True, timeout=600)
            wall = time.perf_counter() - t0
        finally:
            sim.terminate()
            sim.wait(10)
        print(fly.stdout[-600:])
        team = json.loads((tmp / "team" / "team.json").read_text())
        agents = [json.loads((tmp / "team" / f"agent-{i}" / "agent.json").read_text()) for i in range(3)]
    result = {"episode_seed": args.episode_seed, "steps": team["steps"], "cause": team["cause"],
              "metrics": team["metrics"], "agree": team["agree"], "estimated": team["estimated"],
              "disagreements": team["disagreements"], "wall_s": round(wall, 1),
              "decisions": [a["decisions"] for a in agents],
              "decision_p50_ms": [a["latency_p50_ms"] for a in agents],
              "decision_p99_ms": [a["latency_p99_ms"] for a in agents],
              "decision_cpu_p50_ms": [a.get("latency_cpu_p50_ms") for a in agents],
              "decision_cpu_p99_ms": [a.get("latency_cpu_p99_ms") for a in agents],
              "decision_parts_ms": [a.get("latency_parts_ms") for a in agents],
              "exit_reasons": [a["exit_reason"] for a in agents]}
    print(json.dumps(result, indent=2))
    if args.json:
        write_json(args.json, {**result, "run": {**provenance([]), "command": "python benchmarks/team_realtime.py"}})
    return 0 if team["cause"] == "time limit" else 1


if __name__ == "__main__":
    sys.exit(main())
