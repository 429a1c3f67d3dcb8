"""The generalist's recipe over three training seeds: each seed's chosen checkpoint on every case of
``benchmarks/generalist_eval.py``, as the mean and spread of independent runs.

    python benchmarks/generalist_seeds.py runs/gen-s0 runs/gen-s1 runs/gen-s2

Each argument is an exported actor folder (``hgam-fly select RUN --export FOLDER`` writes one: the
checkpoint its rule chose on validation seeds); every case is one ``hgam-fly eval`` of the three on
the same evaluation seeds.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.generalist_eval import CASES  # noqa: E402
from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+", help="one exported actor folder per training seed")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0, help="first evaluation seed (0..9999)")
    ap.add_argument("--json", default=str(ROOT / "docs" / "figures" / "generalist-seeds.json"))
    args = ap.parse_args()
    out_dir = Path(args.json).parent / "generalist-seeds"
    cases = {}
    for name, profile, team, kind in CASES:
        path = out_dir / f"{name}.json"
        cmd = ["hgam-fly", "eval", "--profile", profile, *(["--uavs", team] if team else []),
               "--policy", ",".join(args.folders), "--episodes", str(args.episodes), "--seed", str(args.seed),
               "--json", str(path)]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)
        ev = json.loads(path.read_text())
        res = ev["results"]
        per_seed = {f: {"C": res[f]["C"]["mean"], "F": res[f]["F"]["mean"],
                        "failed": res[f]["collisions"] + res[f]["depletions"]} for f in args.folders}
        cs = [v["C"] for v in per_seed.values()]
        cases[name] = {"kind": kind, "team": ev.get("team") or team, "seeds": per_seed, "C_mean": statistics.mean(cs),
                       "C_sd": statistics.stdev(cs) if len(cs) > 1 else None}
    command = " ".join(["python", "benchmarks/generalist_seeds.py", *sys.argv[1:]])
    write_json(args.json, {"episodes": args.episodes, "seed": args.seed, "folders": args.folders, "cases": cases,
                           "run": {**provenance([]), "command": command}})
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
