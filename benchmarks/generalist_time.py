"""How long the generalist trained, and when it first passed greedy-cover on the validation family.

    python benchmarks/generalist_time.py runs/generalist-hgam-s0 --json docs/figures/generalist-time.json

Greedy-cover flies the same validation missions the run validated on (the family's missions drawn
from seeds 10000 .. 10000 + validate_episodes - 1, as :meth:`Trainer.validate` flies them); the
run's ``progress.csv`` gives each validation's C with its env steps and wall seconds. Reported:
the run's wall and env steps, greedy-cover's validation C, and the first validation at which the
learner's C exceeds it (or that it never did).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402


def main() -> int:
    from hgam_fly.env.family import FamilyPolicy
    from hgam_fly.evaluation.runner import evaluate_family
    from hgam_fly.family import load_family
    from hgam_fly.registry import make_policy
    from hgam_fly.world.layout import VALIDATION_SEED_BASE

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", help="the generalist's run folder")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    run = Path(args.run)
    cfg = json.loads((run / "config.json").read_text())
    family = load_family(cfg["family"])
    n = int(cfg["validate_episodes"])
    teacher = FamilyPolicy(lambda p: make_policy("greedy-cover", p), name="greedy-cover")
    cover = evaluate_family(family, teacher, n, seed=VALIDATION_SEED_BASE).summary["C"]["mean"]
    rows = [r for r in csv.DictReader((run / "progress.csv").open()) if r.get("validation/C")]
    points = [{"env_steps": int(float(r["env_steps"])), "wall_s": float(r["wall_s"]), "C": float(r["validation/C"])}
              for r in rows]
    passed = next((p for p in points if p["C"] > cover), None)
    last = list(csv.DictReader((run / "progress.csv").open()))[-1]
    report = {"run": {**provenance([]), "command": " ".join(["python", "benchmarks/generalist_time.py",
                                                               *sys.argv[1:]])},
              "family": family.name, "validation_episodes": n, "greedy_cover_C": cover, "validations": points,
              "passed_greedy_cover_at": passed, "wall_s": float(last["wall_s"]),
              "env_steps": int(float(last["env_steps"]))}
    if args.json:
        write_json(args.json, report)
    print(f"greedy-cover on the {n} validation missions: C {cover:.3f}")
    for p in points:
        print(f"  {p['env_steps']:>9,} env steps  {p['wall_s'] / 60:6.1f} min  C {p['C']:.3f}")
    print(f"passed greedy-cover at: {passed}" if passed else "never passed greedy-cover")
    print(f"trained {report['env_steps']:,} env steps in {report['wall_s'] / 60:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
