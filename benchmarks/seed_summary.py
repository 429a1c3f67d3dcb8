"""Mean and spread over training seeds from a `hgam-fly eval --json` file.

    python benchmarks/seed_summary.py docs/figures/table2-local.json hgam-s0 hgam-s1 hgam-s2

Prints, for each metric, the mean over the seeds' evaluation means, their standard deviation
(ddof 1) and the min..max, so a table reports the method and not its best seed.
"""

from __future__ import annotations

import json
import statistics
import sys

METRICS = ("C", "omega", "upsilon", "D", "F")


def main(path: str, names: list[str]) -> None:
    results = json.loads(open(path).read())["results"]
    missing = [n for n in names if n not in results]
    if missing:
        raise SystemExit(f"{path}: no results for {', '.join(missing)}; it has {', '.join(results)}")
    print(f"{len(names)} seeds ({', '.join(names)}), {path}")
    for m in METRICS:
        vals = [results[n][m]["mean"] for n in names]
        sd = statistics.stdev(vals) if len(vals) > 1 else float("nan")
        print(f"  {m:8s} mean {statistics.mean(vals):.3f}  sd {sd:.3f}  range {min(vals):.3f}..{max(vals):.3f}")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2:])
