"""The shield's flight stages on the generalist, chosen on validation seeds: C, F and failed
missions of ``policies/generalist-hgam`` with six shields, on every case of the generalist's
evaluation (``benchmarks/generalist_eval.py``), beside greedy-cover and, in dynamic worlds, the
planner.

    python benchmarks/generalist_shield.py --json docs/figures/generalist-shield.json

Each variant is the shipped folder with its manifest's ``action.shield`` changed, in a temporary
folder (``benchmarks/shield_variants.py``'s ``variant_folder``). Seeds ``--seed`` .. (validation
range 10000..19999); evaluation seeds are not used.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from generalist_eval import CASES  # noqa: E402
from shield_variants import variant_folder  # noqa: E402

from hgam_fly.baselines.shield import Shield  # noqa: E402
from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.profile import load_profile  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402

# name: (brake margin or None, battery hold fraction or None, back-off, rendezvous: None without it,
# else what it changes of export's thresholds)
VARIANTS = {
    "steering only (as trained)": (None, None, False, None),
    "brake 0.08, hold 5%": (0.08, 0.05, False, None),
    "brake 0.08, hold 5%, back-off": (0.08, 0.05, True, None),
    "+ rendezvous (shipped)": (0.08, 0.05, True, {}),
    "+ rendezvous, stay within 1.0, stop 0.8": (0.08, 0.05, True, {"near": 1.0, "stop": 0.8}),
    "+ rendezvous, return below 20%": (0.08, 0.05, True, {"return_below": 0.2}),
}


def _scores(r: dict) -> dict:
    return {"C": r["C"]["mean"], "F": r["F"]["mean"], "collisions": int(r["collisions"]),
            "depletions": int(r["depletions"])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=10_000, help="first validation seed (10000..19999)")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    if not (10_000 <= args.seed and args.seed + args.episodes <= 20_000):
        ap.error("the seeds must lie in the validation range 10000..19999")
    cases = {}
    with tempfile.TemporaryDirectory(prefix="hgam-gen-shield-") as tmp:
        folders = [variant_folder("generalist-hgam", Path(tmp) / f"v{i}", *stages)
                   for i, stages in enumerate(VARIANTS.values())]
        for name, profile, team, kind in CASES:
            baselines = ["greedy-cover", *(["planner"] if kind == "dynamic" else [])]
            out = Path(tmp) / f"{name}.json"
            subprocess.run([str(Path(sys.executable).parent / "hgam-fly"), "eval", "--profile", profile,
                            *(["--uavs", team] if team else []), "--policy", ",".join(folders + baselines),
                            "--episodes", str(args.episodes), "--seed", str(args.seed), "--json", str(out)],
                           check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
            res = list(json.loads(out.read_text())["results"].values())
            variants = {v: _scores(r) for v, r in zip(VARIANTS, res[:len(VARIANTS)], strict=True)}
            cases[name] = {"kind": kind, "variants": variants,
                           "baselines": {b: _scores(r) for b, r in zip(baselines, res[len(VARIANTS):], strict=True)}}
            cells = "; ".join(f"{v}: {s['C']:.3f} ({s['collisions']}+{s['depletions']})"
                              for v, s in {**cases[name]["variants"], **cases[name]["baselines"]}.items())
            print(f"{name}: {cells}", flush=True)
    if args.json:
        stages = Shield.from_profile(load_profile("paper-2m1c"), flight=True)
        command = " ".join(["python", "benchmarks/generalist_shield.py", *sys.argv[1:]])
        write_json(args.json, {"policy": "generalist-hgam", "episodes": args.episodes, "seed": args.seed,
                               "variants": {k: {"brake_margin": m, "hold_below": h, "back_off": b,
                                                "rendezvous": None if r is None else {**stages.rendezvous, **r}}
                                            for k, (m, h, b, r) in VARIANTS.items()},
                               "cases": cases, "run": {**provenance([]), "command": command}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
