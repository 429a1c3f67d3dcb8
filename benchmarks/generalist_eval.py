"""The generalist HGAM against the baselines on worlds and teams it was not trained on, in one file.

    python benchmarks/generalist_eval.py --episodes 100 --seed 400 --json docs/figures/generalist-eval.json
    python benchmarks/generalist_eval.py --episodes 100 --seed 500 --json docs/figures/generalist-eval-500.json \
        --case-dir docs/figures/generalist-500        # a second, fresh block of evaluation seeds

Every case is one ``hgam-fly eval`` (evaluation seeds ``--seed`` ..; each case's own JSON next to
the aggregate, in ``docs/figures/generalist/`` or ``--case-dir``), policies by the names a user types: ``hgam``
resolves to the shipped generalist wherever no specialist of that profile and team is shipped.

- dynamic worlds (every shipped dynamic profile): hgam, greedy-cover, planner and the privileged
  ``planner-replan`` (its upper bound); the figure is hgam's C over the better of greedy-cover and
  planner (target >= 1.05) and its depletions against greedy-cover's;
- other teams and worlds (``--uavs 3m1c`` / ``4m2c`` on paper-2m1c, city-4m2c, sparse-3m1c,
  paper-2m1c-dense): C and F against greedy-cover's;
- 6m3c on paper-2m1c, beyond the family's largest team (zero-shot): C against greedy-cover's.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402

DYNAMIC = ("paper-2m1c-dynamic", "paper-2m1c-windy", "paper-2m1c-blackout")
CASES = (
    *[(name, name, None, "dynamic") for name in DYNAMIC],
    ("paper-2m1c-3m1c", "paper-2m1c", "3m1c", "team"),
    ("paper-2m1c-4m2c", "paper-2m1c", "4m2c", "team"),
    ("city-4m2c", "city-4m2c", None, "team"),
    ("sparse-3m1c", "sparse-3m1c", None, "team"),
    ("paper-2m1c-dense", "paper-2m1c-dense", None, "team"),
    ("paper-2m1c-6m3c", "paper-2m1c", "6m3c", "zero-shot"),
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0, help="first evaluation seed (0..9999)")
    ap.add_argument("--json", default=str(ROOT / "docs" / "figures" / "generalist-eval.json"))
    ap.add_argument("--only", default=None, help="comma-separated case names (default: all)")
    ap.add_argument("--case-dir", default=None,
                    help="folder of each case's own JSON (default: generalist/ beside --json)")
    args = ap.parse_args()
    out_dir = Path(args.case_dir) if args.case_dir else Path(args.json).parent / "generalist"
    only = set(args.only.split(",")) if args.only else None
    cases = {}
    for name, profile, team, kind in CASES:
        if only is not None and name not in only:
            continue
        policies = "hgam,greedy-cover,planner" + (",planner-replan" if kind == "dynamic" else "")
        path = out_dir / f"{name}.json"
        cmd = ["hgam-fly", "eval", "--profile", profile, *(["--uavs", team] if team else []), "--policy", policies,
               "--episodes", str(args.episodes), "--seed", str(args.seed), "--json", str(path)]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)
        d = json.loads(path.read_text())
        cases[name] = {"kind": kind, "profile": profile, "team": d.get("team"), "results": d["results"],
                       "file": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)}
    previous = json.loads(Path(args.json).read_text()) if Path(args.json).is_file() and only else {}
    merged = {**previous.get("cases", {}), **cases}
    command = " ".join(["python", "benchmarks/generalist_eval.py", *sys.argv[1:]])
    write_json(args.json, {"episodes": args.episodes, "seed": args.seed, "cases": merged,
                           "run": {**provenance([]), "command": command}})
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
