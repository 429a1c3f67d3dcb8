"""A `hgam-fly eval --json` file as a Markdown table, with the paper's rows beside it.

    python benchmarks/markdown_table.py docs/figures/table3-global.json hgam,greedy,planner --paper global

Columns are the policies named (in that order); ``--paper local|global`` appends the paper's
Table 2 / Table 3 rows for the algorithms it reports. ``--seeds NAME=a,b,c`` adds a column with
the mean over the listed runs and their standard deviation (training seeds of one method).
"""

from __future__ import annotations

import argparse
import json
import statistics

from hgam_fly.cli.common import METRIC_LABELS
from hgam_fly.cli.evaluate import PAPER_TABLES


def table(path: str, names: list[str], paper: str | None, seeds: dict[str, list[str]]) -> str:
    results = json.loads(open(path).read())["results"]
    ref = PAPER_TABLES[paper] if paper else {}
    head = [*seeds, *names, *(f"paper {n}" for n in ref)]
    lines = ["| metric ↑ | " + " | ".join(head) + " |", "|" + " --- |" * (len(head) + 1)]
    for key, label in METRIC_LABELS.items():
        cells = []
        for members in seeds.values():
            vals = [results[m][key]["mean"] for m in members]
            cells.append(f"{statistics.mean(vals):.3f} (sd {statistics.stdev(vals):.3f})")
        cells += [f"{results[n][key]['mean']:.3f} ± {results[n][key]['ci95']:.3f}" for n in names]
        cells += [f"{ref[n][key]:.3f}" for n in ref]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    ends = [" ".join(f"{results[m]['collisions']:.0f}/{results[m]['depletions']:.0f}" for m in members)
            for members in seeds.values()]
    ends += [f"{results[n]['collisions']:.0f} / {results[n]['depletions']:.0f}" for n in names]
    lines.append("| ended by collision / depletion (of 100) | " + " | ".join(ends + [""] * len(ref)) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json")
    ap.add_argument("names", help="comma-separated policy names as in the file")
    ap.add_argument("--paper", choices=("local", "global"), default=None)
    ap.add_argument("--seeds", action="append", default=[], metavar="NAME=a,b,c")
    args = ap.parse_args()
    seeds = {}
    for item in args.seeds:
        name, members = item.split("=", 1)
        seeds[name] = members.split(",")
    print(table(args.json, [n for n in args.names.split(",") if n], args.paper, seeds))


if __name__ == "__main__":
    main()
