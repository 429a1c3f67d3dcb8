"""The flight stages of the action shield, varied on the paper-2m1c specialists: C, collisions and
dry endings of ``hgam-s0..s2`` on two blocks of 300 validation episodes per variant.

    python benchmarks/shield_variants.py --json docs/figures/shield-variants.json

Each variant is the shipped folder with its manifest's ``action.shield`` changed, in a temporary
folder, flown with ``hgam-fly eval``. The stages (hold below 5%, brake margin 0.08) were chosen
from this table; back-off, chosen on the windy world (``benchmarks/generalist_shield.py``), is
checked here to change nothing where no wind blows. Evaluation seeds are not used.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hgam_fly.baselines.shield import Shield  # noqa: E402
from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.profile import load_profile  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402

VARIANTS = {                  # name: (brake margin or None, battery hold fraction or None, back-off)
    "steering only (as trained)": (None, None, False),
    "hold 5%": (None, 0.05, False),
    "hold 3%, brake 0.08": (0.08, 0.03, False),
    "hold 5%, brake 0.05": (0.05, 0.05, False),
    "hold 5%, brake 0.08 (the specialists' manifests)": (0.08, 0.05, False),
    "hold 5%, brake 0.08, back-off (export's flight stages)": (0.08, 0.05, True),
    "hold 10%, brake 0.08": (0.08, 0.10, False),
    "hold 5%, brake 0.12": (0.12, 0.05, False),
}
BLOCKS = (10000, 10300)
EPISODES = 300


def variant_shield(margin: float | None, hold: float | None, back_off: bool, rendezvous: dict | None = None) -> dict:
    """The manifest's ``action.shield`` of the flight stages with the brake margin and hold fraction
    given (None: without that stage), back-off on or off, and the rendezvous with the thresholds
    ``rendezvous`` overrides (None: without it; ``{}``: export's)."""
    flight = Shield.from_profile(load_profile("paper-2m1c"), flight=True)
    brake = None if margin is None else {**flight.brake, "margin": margin, "back_off": back_off}
    hold_stage = None if hold is None else {"below": hold, "energy_at": flight.hold[1]}
    meet = None if rendezvous is None else {**flight.rendezvous, **rendezvous}
    return Shield(flight.beams, flight.view, flight.safe, brake, hold_stage, meet).to_dict()


def variant_folder(policy: str, dst: Path, margin: float | None, hold: float | None, back_off: bool,
                   rendezvous: dict | None = None) -> str:
    """A copy of the shipped ``policies/<policy>`` at ``dst`` flying :func:`variant_shield`'s stages."""
    shutil.copytree(ROOT / "policies" / policy, dst)
    manifest = json.loads((dst / "manifest.json").read_text())
    manifest["action"]["shield"] = variant_shield(margin, hold, back_off, rendezvous)
    (dst / "manifest.json").write_text(json.dumps(manifest))
    return str(dst)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="hgam-shield-") as tmp:
        for name, (margin, hold, back_off) in VARIANTS.items():
            folders = [variant_folder(f"paper-2m1c-hgam-s{seed}", Path(tmp) / f"v{len(rows)}-s{seed}", margin, hold,
                                      back_off) for seed in (0, 1, 2)]
            row = {"variant": name, "brake_margin": margin, "hold_below": hold, "back_off": back_off, "blocks": {}}
            for first in BLOCKS:
                out = Path(tmp) / f"v{len(rows)}-{first}.json"
                subprocess.run([str(Path(sys.executable).parent / "hgam-fly"), "eval", "--profile", "paper-2m1c",
                                "--policy", ",".join(folders), "--episodes", str(EPISODES), "--seed", str(first),
                                "--json", str(out)], check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
                res = json.loads(out.read_text())["results"]
                row["blocks"][f"{first}..{first + EPISODES - 1}"] = [
                    {"seed": s, "C": r["C"]["mean"], "collisions": int(r["collisions"]),
                     "depletions": int(r["depletions"])} for s, r in zip((0, 1, 2), res.values(), strict=True)]
            rows.append(row)
            cells = "; ".join(" / ".join(f"{x['C']:.3f} ({x['collisions']}+{x['depletions']})" for x in b)
                              for b in row["blocks"].values())
            print(f"{name}: {cells}", flush=True)
    if args.json:
        write_json(args.json, {"profile": "paper-2m1c", "policies": ["hgam-s0", "hgam-s1", "hgam-s2"],
                               "episodes_per_block": EPISODES, "rows": rows,
                               "run": {**provenance([]), "command": "python benchmarks/shield_variants.py"}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
