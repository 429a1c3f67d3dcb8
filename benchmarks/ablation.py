"""Does attention help? The same recipe and budget on a family, four ways to read the neighbour set.

    python benchmarks/ablation.py --family generalist --budget 150000 --episodes 100 \
        --json docs/figures/ablation-family.json

One training seed (0) per variant, every variant the recipe (DAgger from greedy-cover, then CTDE
fine-tuning) at the same ``--budget``, two trainings at a time (one numba thread each):

- ``hgam``: the set actor with graph attention over the neighbours (the shipped architecture);
- ``maddpg``: MADDPG's MLP over the padded node set, flattened;
- ``mean``: the set actor with a mean over the neighbours instead of attention;
- ``none``: the set actor with no neighbour input at all.

All four share the graph critic. Each variant's last checkpoint (no choice among checkpoints)
flies the family's missions on evaluation seeds ``0 .. episodes - 1``, greedy-cover beside them.
Also ``--pure-rl``: the same budget from scratch, no teacher and no shield, as the paper trains.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hgam_fly.jsonio import write_json  # noqa: E402
from hgam_fly.provenance import provenance  # noqa: E402

VARIANTS = {
    "hgam": ["--algo", "hgam"],
    "maddpg": ["--algo", "maddpg"],
    "mean": ["--algo", "hgam", "--set", "ddpg.set_encoder=mean"],
    "none": ["--algo", "hgam", "--set", "ddpg.set_encoder=none"],
}
PURE_RL = ["--algo", "hgam", "--from-scratch", "--set", "shield=false"]


def _train_all(jobs: dict[str, list[str]], out: Path, family: str, budget: int, parallel: int) -> None:
    """Run ``hgam-fly train`` for every job, ``parallel`` at a time (a finished one resumes and ends at once)."""
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    pending = list(jobs.items())
    running: dict[str, subprocess.Popen] = {}
    while pending or running:
        while pending and len(running) < parallel:
            name, extra = pending.pop(0)
            run = out / name
            cmd = [sys.executable, "-m", "hgam_fly.cli", "train", "--family", family, "--seed", "0",
                   "--budget", str(budget), "--out", str(run), "--device", "cpu", *extra]
            if (run / "checkpoint.pt").is_file():
                cmd.append("--resume")
            log = open(out / f"{name}.log", "a")
            running[name] = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        time.sleep(5)
        for name, proc in list(running.items()):
            if proc.poll() is not None:
                if proc.returncode != 0:
                    raise SystemExit(f"training {name} failed (exit {proc.returncode}); see {out / name}.log")
                del running[name]


def _train_wall(run: Path) -> float | None:
    """The run's own training wall time (seconds, the last row of its progress.csv): a resumed job
    counts the time of every part, not only the last."""
    rows = (run / "progress.csv").read_text().strip().splitlines() if (run / "progress.csv").is_file() else []
    if len(rows) < 2:
        return None
    header, last = rows[0].split(","), rows[-1].split(",")
    return float(last[header.index("wall_s")])


def _evaluate(policies: list[str], family: str, episodes: int, json_path: Path) -> dict:
    cmd = [sys.executable, "-m", "hgam_fly.cli", "eval", "--family", family, "--policy", ",".join(policies),
           "--episodes", str(episodes), "--seed", "0", "--json", str(json_path)]
    subprocess.run(cmd, check=True)
    return json.loads(json_path.read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--family", default="generalist")
    ap.add_argument("--budget", type=int, default=150_000)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--parallel", type=int, default=2)
    ap.add_argument("--out", default="runs/ablation")
    ap.add_argument("--pure-rl", action="store_true", help="also train from scratch without teacher or shield")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = dict(VARIANTS)
    if args.pure_rl:
        jobs["pure-rl"] = PURE_RL
    _train_all(jobs, out, args.family, args.budget, args.parallel)
    walls = {name: _train_wall(out / name) for name in jobs}
    evaluated = _evaluate([str(out / n) for n in jobs] + ["greedy-cover"], args.family, args.episodes,
                          out / "eval.json")
    results = {name: evaluated["results"][str(out / name)] for name in jobs}
    results["greedy-cover"] = evaluated["results"]["greedy-cover"]
    report = {"family": args.family, "budget": args.budget, "seed": 0, "episodes": args.episodes,
              "eval_seeds": [0, args.episodes - 1], "results": results,
              "train_wall_s": {k: (round(v, 1) if v is not None else None) for k, v in walls.items()},
              "run": {**provenance([]), "command": " ".join(["python", "benchmarks/ablation.py", *sys.argv[1:]])}}
    if args.json:
        write_json(args.json, report)
    for name, r in results.items():
        print(f"{name:>12}: C {r['C']['mean']:.3f} ± {r['C']['ci95']:.3f}  F {r['F']['mean']:.3f}  "
              f"collisions/depletions {r['collisions']:.0f}/{r['depletions']:.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
