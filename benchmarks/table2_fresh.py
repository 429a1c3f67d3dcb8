"""Table 2's HGAM on disjoint blocks of evaluation seeds: the three training seeds and the shipped
``hgam``, as they ship (with their action shield), and how many missions fail.

    python benchmarks/table2_fresh.py --json docs/figures/table2-fresh.json

Blocks: seeds 0..99 (Table 2's own) and two blocks no choice was made on, 3000..3099 and
4000..4099. Each block is one ``hgam-fly eval`` run.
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

from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402

BLOCKS = (0, 3000, 4000)
EPISODES = 100
POLICIES = "hgam-s0,hgam-s1,hgam-s2,hgam"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    blocks = {}
    with tempfile.TemporaryDirectory(prefix="hgam-table2-") as tmp:
        for first in BLOCKS:
            out = Path(tmp) / f"{first}.json"
            subprocess.run([str(Path(sys.executable).parent / "hgam-fly"), "eval", "--profile", "paper-2m1c",
                            "--policy", POLICIES, "--episodes", str(EPISODES), "--seed", str(first),
                            "--json", str(out)], check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
            res = json.loads(out.read_text())["results"]
            blocks[f"{first}..{first + EPISODES - 1}"] = res
            summary = ", ".join(f"{k} C {v['C']['mean']:.3f} F {v['F']['mean']:.3f} "
                                f"failed {v['collisions'] + v['depletions']:.0f}" for k, v in res.items())
            print(f"seeds {first}..{first + EPISODES - 1}: {summary}", flush=True)
    if args.json:
        write_json(args.json, {"profile": "paper-2m1c", "episodes": EPISODES, "blocks": blocks,
                               "run": {**provenance([]), "command": "python benchmarks/table2_fresh.py"}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
