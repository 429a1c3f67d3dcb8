"""Three seeds as one Ray command against the same three started by hand side by side.

    python benchmarks/seeds_ray.py --budget 40000 --json docs/figures/seeds-ray.json

By hand: three ``hgam-fly train --seed s`` processes at once, as one would start them with
``nohup ... &`` (their wall: from the first start to the last exit), then the same with
``NUMBA_NUM_THREADS=1`` for each (what the Ray tasks set on a shared machine). As one command:
``hgam-fly train --seeds 0,1,2 --ray local`` (its wall: the whole command, Ray's start-up and
each seed's final validation included). Then the hand runs' final actors are validated as the
Ray seeds' were (:meth:`Trainer.validate`, the same validation episodes), and the metrics are
compared seed by seed: a run is deterministic per seed, so they must be equal.
The target: the Ray command's wall at most 1.15x the hand runs'.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402

METRICS = ("C", "omega", "upsilon", "D", "F")


def _validate_run(run_dir: Path) -> dict:
    """The final actors of a finished ``hgam-fly train`` run, validated as a seed's are."""
    import torch

    from hgam_fly.learning.config import config_from_dict
    from hgam_fly.learning.train import Trainer

    torch.set_num_threads(1)       # as in training: the same arithmetic as the seed's own validation
    cfg = config_from_dict(json.loads((run_dir / "config.json").read_text()))
    tr = Trainer(cfg)
    tr.load()
    scores = tr.validate()
    return {**{k: scores[f"validation/{k}"] for k in METRICS}, "env_steps": tr.env_steps}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--budget", type=int, default=40_000)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    hgam = [sys.executable, "-m", "hgam_fly.cli", "train", "--profile", "paper-2m1c", "--budget", str(args.budget)]
    with tempfile.TemporaryDirectory(prefix="hgam-seeds-") as tmp:
        tmp = Path(tmp)
        def by_hand(folder: str, env: dict | None = None) -> float:
            t0 = time.perf_counter()
            procs = [subprocess.Popen([*hgam, "--seed", str(s), "--out", str(tmp / folder / f"seed-{s}")],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      env=None if env is None else {**os.environ, **env}) for s in seeds]
            codes = [p.wait() for p in procs]
            if any(codes):
                raise SystemExit(f"a hand-started run failed: exit codes {codes}")
            return time.perf_counter() - t0

        hand_wall = by_hand("hand")
        # the same, each told to run numba on one thread (what the Ray tasks do on a shared machine)
        hand_one_wall = by_hand("hand-one-thread", {"NUMBA_NUM_THREADS": "1"})
        t0 = time.perf_counter()
        subprocess.run([*hgam, "--seeds", args.seeds, "--ray", "local", "--out", str(tmp / "ray")], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        ray_wall = time.perf_counter() - t0
        on_ray = json.loads((tmp / "ray" / "summary.json").read_text())["seeds"]
        by_hand = {str(s): _validate_run(tmp / "hand" / f"seed-{s}") for s in seeds}
    same = {s: all(on_ray[s][k] == by_hand[s][k] or (on_ray[s][k] != on_ray[s][k] and by_hand[s][k] != by_hand[s][k])
                   for k in (*METRICS, "env_steps")) for s in by_hand}
    result = {"budget": args.budget, "seeds": seeds, "hand_wall_s": round(hand_wall, 1),
              "hand_one_thread_wall_s": round(hand_one_wall, 1), "ray_wall_s": round(ray_wall, 1),
              "ray_over_hand": round(ray_wall / hand_wall, 3), "target_ray_over_hand": 1.15,
              "ray": on_ray, "hand": by_hand, "same_metrics": same}
    print(json.dumps({k: v for k, v in result.items() if k not in ("ray", "hand")}, indent=1))
    if args.json:
        write_json(args.json, {**result, "run": {**provenance([]), "command": "python benchmarks/seeds_ray.py "
                                                  f"--budget {args.budget}"}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
